#!/bin/bash
# N of PLAN.md: primitive_near's distance chosen on training objects (first 40 of train.npz, seed 0, 2 rounds), the
# gate beside it for reference; then (run with FINAL=D) that D on both evaluation sets.
set -e
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
B=docs/results/category_coverage
C="--splits train --objects 40 --seeds 0 --rounds 2 --workers 2 --no-progress"
if [ -z "$FINAL" ]; then
  python -m graspgf_drake.evaluate --policies primitive_timed $C --out $B/train_gate
  for d in 0.10 0.14 0.18 0.22; do
    python -m graspgf_drake.evaluate --policies primitive_near --near-distance $d $C --out $B/train_near_$d
  done
else
  E="--policies primitive_near --near-distance $FINAL --splits seen_unseen unseen_category --seeds 0 --rounds 2 --workers 2 --no-progress"
  python -m graspgf_drake.evaluate $E --objects 40 --out $B/first_near_$FINAL
  python -m graspgf_drake.evaluate $E --objects-from 40 --out $B/fresh_near_$FINAL
fi
