#!/bin/bash
# D of PLAN.md: the extra cones' grasps (resumable), D's data, D's training (the default primitive's command, the same
# step count), its export, and D run as `primitive_timed` on the fresh set. W=/tmp/rl5 by default (scratch: the
# synthesis outputs, the combined data and the training folder); the exported checkpoint lands in checkpoints/.
set -e
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
W=${W:-/tmp/rl5}; B=docs/results/category_coverage
for part in "a 25 34" "b 35 44" "c 45 54"; do
  set -- $part
  python -m graspgf_drake.grasps.synthesize --names $(printf 'cone_%03d ' $(seq $2 $3)) --workers 1 --out $W/cones_$1.npz
done
python $B/make_data.py $W/train_plus_unseen_first_cones.npz $W/cones_a.npz $W/cones_b.npz $W/cones_c.npz
python -m graspgf_drake.score.train --data $W/train_plus_unseen_first_cones.npz --val-fraction 0.1 --arch small \
    --out $W/score_D --epochs 100000 --batch-size 64 --max-steps 8553 --checkpoint-every 500 --val-every 5 \
    --threads ${THREADS:-2} --seed 0
python -m graspgf_drake.score.export $W/score_D/best.pt checkpoints/graspgf_primitive_diagnostic_cones.pt
python -m graspgf_drake.evaluate --policies primitive_timed --checkpoint checkpoints/graspgf_primitive_diagnostic_cones.pt \
    --splits seen_unseen unseen_category --objects-from 40 --seeds 0 --rounds 2 --workers 2 --no-progress --out $B/fresh_D
