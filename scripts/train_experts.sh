#!/usr/bin/env bash
# Train the shipped expert policies under the current benchmark (grasp-v3): v3, v5, v6, v7
# each on its own design with one recipe (standard budget, rows where the script fails,
# grasp choice, seed 0), then the poses experts of v3 and v5, and score each at seed 0,
# 32 goals, paired with its own script (`<out>.metric.json`).
# Each training checkpoints as it goes; running this again resumes a stopped one
# (`studio train --resume <out>.train`) and skips a finished one (`<out>.metric.json`
# exists). Outputs go to checkpoints/experts/ (OUT=DIR to change); a finished expert ships as
# <out>, <out>.metric.json and its record (scripts/training_record.py) in
# studio/policies/experts/.
# Usage: scripts/train_experts.sh [v5 v6 v7 v3 poses-v5 poses-v3]
set -euo pipefail
cd "$(dirname "$0")/.."
STUDIO=${STUDIO:-.venv/bin/studio}
OUT=${OUT:-checkpoints/experts}
[ "$#" -gt 0 ] || set -- v5 v6 v7 v3 poses-v5 poses-v3
for what in "$@"; do
  case "$what" in
    v3|v5|v6|v7) design=$what; level=grasp; out="$OUT/$what.pt" ;;
    poses-v3|poses-v5) design=${what#poses-}; level=poses; out="$OUT/poses/$design.pt" ;;
    *) echo "unknown expert $what (allowed: v5 v6 v7 v3 poses-v5 poses-v3)" >&2; exit 2 ;;
  esac
  if [ -e "$out.metric.json" ]; then echo "$what: done ($out.metric.json)"; continue; fi
  mkdir -p "$(dirname "$out")"
  if [ ! -e "$out" ]; then
    if [ -e "$out.train/state.pt" ]; then
      "$STUDIO" train --resume "$out.train"
    else
      "$STUDIO" train --design "$design" --level "$level" --budget standard --focus \
        --choose-grasps --seed 0 --out "$out"
    fi
  fi
  "$STUDIO" evaluate --design "$design" --level "$level" --policy "$out" --against scripted \
    --goals 32 --seed 0 --json > "$out.metric.json.part"
  mv "$out.metric.json.part" "$out.metric.json"
done
