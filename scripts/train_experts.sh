#!/usr/bin/env bash
# Retrain the shipped expert policies (studio/policies/experts/*.pt) exactly as they were made.
# Each run checkpoints as it goes; `studio train --resume studio/policies/experts/v5.pt.train`
# continues a stopped one. Usage: scripts/train_experts.sh [v5 v3 v6 v7 v5-reorient]
set -euo pipefail
cd "$(dirname "$0")/.."
STUDIO=${STUDIO:-.venv/bin/studio}
[ "$#" -gt 0 ] || set -- v5 v3 v6 v7 v5-reorient
for what in "$@"; do
  case "$what" in
    v5) "$STUDIO" train --design v5 --budget standard --seed 0 --out studio/policies/experts/v5.pt ;;
    v3) "$STUDIO" train --design v3 --budget quick --seed 0 --out studio/policies/experts/v3.pt ;;
    # v6, v7: the v5 expert fine-tuned on the design (a one-hop transfer), stone budget
    v6|v7) "$STUDIO" train --design "$what" --init studio/policies/experts/v5.pt --budget stone \
             --seed 0 --out "studio/policies/experts/$what.pt" ;;
    v5-reorient) "$STUDIO" train --design v5 --level reorient --budget stone --seed 0 \
                   --out studio/policies/experts/reorient/v5.pt ;;
    *) echo "unknown expert $what (allowed: v5 v3 v6 v7 v5-reorient)" >&2; exit 2 ;;
  esac
done
