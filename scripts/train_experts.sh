#!/usr/bin/env bash
# Train the expert policies (studio/policies/experts/*.pt): v3, v5, v6, v7 each on its own design,
# standard budget, seed 0 (the grasp-v1 experts shipped now were made differently: see
# docs/policies.md).
# Each run checkpoints as it goes; `studio train --resume studio/policies/experts/v5.pt.train`
# continues a stopped one. Usage: scripts/train_experts.sh [v5 v3 v6 v7 v5-reorient]
set -euo pipefail
cd "$(dirname "$0")/.."
STUDIO=${STUDIO:-.venv/bin/studio}
[ "$#" -gt 0 ] || set -- v5 v3 v6 v7 v5-reorient
for what in "$@"; do
  case "$what" in
    # Issue 13: every preset trained on its own design with the same budget and seed.
    v3|v5|v6|v7) "$STUDIO" train --design "$what" --budget standard --seed 0 \
                   --out "studio/policies/experts/$what.pt" ;;
    v5-reorient) "$STUDIO" train --design v5 --level reorient --budget stone --seed 0 \
                   --out studio/policies/experts/reorient/v5.pt ;;
    *) echo "unknown expert $what (allowed: v5 v3 v6 v7 v5-reorient)" >&2; exit 2 ;;
  esac
done
