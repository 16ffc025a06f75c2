#!/bin/bash
# TL of PLAN.md: primitive_timed with the thumb over the last K ticks only, K chosen on training objects (the 80
# episodes of tune_near.sh; the gate's own episodes there are the reference); then (FINAL=K) that K on both sets.
set -e
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
B=docs/results/category_coverage
C="--policies primitive_timed --seeds 0 --rounds 2 --workers 2 --no-progress"
if [ -z "$FINAL" ]; then
  for k in 10 15 20; do
    python -m graspgf_drake.evaluate $C --thumb-close-steps $k --splits train --objects 40 --out $B/train_thumb_$k
  done
else
  E="$C --thumb-close-steps $FINAL --splits seen_unseen unseen_category"
  python -m graspgf_drake.evaluate $E --objects 40 --out $B/first_thumb_$FINAL
  python -m graspgf_drake.evaluate $E --objects-from 40 --out $B/fresh_thumb_$FINAL
fi
