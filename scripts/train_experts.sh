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
# v5-hand-noise is the policy-class experiment of docs/results/2026-12-24-experts-v3.md (v5's
# recipe with 5x the hand's exploration noise), into checkpoints/experts/variants/.
# Usage: scripts/train_experts.sh [v5 v6 v7 v3 poses-v5 poses-v3 v5-hand-noise]
set -euo pipefail
cd "$(dirname "$0")/.."
STUDIO=${STUDIO:-.venv/bin/studio}
OUT=${OUT:-checkpoints/experts}
[ "$#" -gt 0 ] || set -- v5 v6 v7 v3 poses-v5 poses-v3
for what in "$@"; do
  extra=()
  case "$what" in
    v3|v5|v6|v7) design=$what; level=grasp; out="$OUT/$what.pt" ;;
    v5-hand-noise) design=v5; level=grasp; out="$OUT/variants/v5-hand0.05.pt"
                   extra=(--hand-noise 0.05) ;;
    poses-v3|poses-v5) design=${what#poses-}; level=poses; out="$OUT/poses/$design.pt" ;;
    *) echo "unknown expert $what (allowed: v5 v6 v7 v3 poses-v5 poses-v3 v5-hand-noise)" >&2
       exit 2 ;;
  esac
  if [ -e "$out.metric.json" ]; then echo "$what: done ($out.metric.json)"; continue; fi
  mkdir -p "$(dirname "$out")"
  # a training stopped part-way (SIGTERM) leaves a usable policy file: finish it first
  if [ -e "$out" ] && ! "${STUDIO%/studio}/python" -c "import sys, torch
from studio.learn.budgets import BUDGETS
t = torch.load(sys.argv[1], weights_only=True).get('training') or {}
sys.exit(0 if t.get('steps', 0) >= BUDGETS['standard'].total_steps else 1)" "$out"; then
    mv "$out" "$out.partial"
  fi
  if [ ! -e "$out" ]; then
    if [ -e "$out.train/state.pt" ]; then
      "$STUDIO" train --resume "$out.train"
    else
      "$STUDIO" train --design "$design" --level "$level" --budget standard --focus \
        --choose-grasps --seed 0 --out "$out" "${extra[@]}"
    fi
  fi
  "$STUDIO" evaluate --design "$design" --level "$level" --policy "$out" --against scripted \
    --goals 32 --seed 0 --json > "$out.metric.json.part"
  mv "$out.metric.json.part" "$out.metric.json"
done
