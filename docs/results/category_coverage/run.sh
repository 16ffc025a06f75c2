#!/bin/bash
# D of PLAN.md: the extra cones' grasps (committed in grasps/; rerunning resumes them: nothing to do), D's data,
# D's training (the default primitive's command, the same step count), its export, and D run as `primitive_timed`
# on the fresh set. W=/tmp/rl5 by default (scratch: the
# combined data and the training folder); the exported checkpoint lands in checkpoints/.
set -e
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
W=${W:-/tmp/rl5}; B=docs/results/category_coverage
for part in "a 25 34" "b 35 44" "c 45 54"; do
  set -- $part
  python -m graspgf_drake.grasps.synthesize --names $(printf 'cone_%03d ' $(seq $2 $3)) --workers 1 --out $B/grasps/cones_$1.npz
done
python $B/make_data.py $W/train_plus_unseen_first_cones.npz $B/grasps/cones_a.npz $B/grasps/cones_b.npz \
    $B/grasps/cones_c.npz
python -m graspgf_drake.score.train --data $W/train_plus_unseen_first_cones.npz --val-fraction 0.1 --arch small \
    --out $W/score_D --epochs 100000 --batch-size 64 --max-steps 8553 --checkpoint-every 500 --val-every 5 \
    --threads ${THREADS:-2} --seed 0
python -m graspgf_drake.score.export $W/score_D/best.pt checkpoints/graspgf_primitive_diagnostic_cones.pt
python -m graspgf_drake.evaluate --policies primitive_timed --checkpoint checkpoints/graspgf_primitive_diagnostic_cones.pt \
    --splits seen_unseen unseen_category --objects-from 40 --seeds 0 --rounds 2 --workers 2 --no-progress --out $B/fresh_D
# D2 (PLAN.md addendum): the default primitive and D with the hand's collisions off until the lift, fresh unseen categories
for c in default:checkpoints/graspgf_primitive_1592.pt D:checkpoints/graspgf_primitive_diagnostic_cones.pt; do
  python -m graspgf_drake.evaluate --policies primitive:nocoll --checkpoint ${c#*:} --splits unseen_category \
      --objects-from 40 --seeds 0 --rounds 2 --workers 2 --no-progress --out $B/fresh_nocoll_${c%%:*}
done
python -m graspgf_drake.evaluation.runs "default primitive=docs/results/fresh/main:primitive_timed" \
    "D=$B/fresh_D:primitive_timed" "scripted closer (privileged J*)=docs/results/fresh/main:scripted" \
    --categories --out $B/runs_D > /dev/null
python -m graspgf_drake.evaluation.runs "default primitive, nocoll=$B/fresh_nocoll_default:primitive:nocoll" \
    "D, nocoll=$B/fresh_nocoll_D:primitive:nocoll" --categories --out $B/runs_D_nocoll > /dev/null
# D3 (PLAN.md addendum 2): the default with collisions off on the first set's two splits and the fresh seen categories
python -m graspgf_drake.evaluate --policies primitive:nocoll --checkpoint checkpoints/graspgf_primitive_1592.pt \
    --splits seen_unseen unseen_category --objects 40 --seeds 0 --rounds 2 --workers 2 --no-progress --out $B/first_nocoll_default
python -m graspgf_drake.evaluate --policies primitive:nocoll --checkpoint checkpoints/graspgf_primitive_1592.pt \
    --splits seen_unseen --objects-from 40 --seeds 0 --rounds 2 --workers 2 --no-progress --out $B/fresh_nocoll_default_seen
python -m graspgf_drake.evaluation.runs "time-gated primitive=docs/results:primitive_timed" \
    "default primitive, nocoll=$B/first_nocoll_default:primitive:nocoll" "scripted closer (privileged J*)=docs/results:scripted" \
    --categories --out $B/runs_first_nocoll > /dev/null
# D4 (PLAN.md addendum 3): the privileged closer with collisions off until the lift, fresh unseen categories
python -m graspgf_drake.evaluate --policies scripted:nocoll --splits unseen_category --objects-from 40 --seeds 0 --rounds 2 \
    --workers 2 --no-progress --out $B/fresh_nocoll_scripted
# D5 (PLAN.md addendum 4): the privileged closer with collisions on, closing over the last 15 ticks
python -m graspgf_drake.evaluate --policies scripted --close-steps 15 --splits unseen_category --objects-from 40 --seeds 0 \
    --rounds 2 --workers 2 --no-progress --out $B/fresh_scripted_k15
