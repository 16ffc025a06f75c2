#!/bin/bash
# W of PLAN.md: the 'wide' score network trained as the default primitive was (same data, split, seed, batch),
# exported, then run as primitive:nocoll and primitive_timed on both evaluation sets, and paired with the default
# primitive's records of the same episodes. W=/tmp/rl5 by default holds the training folder (scratch); the export
# lands in checkpoints/. Every step resumes: rerunning after a kill continues where it stopped.
set -e
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
W=${W:-/tmp/rl5}; B=docs/results/primitive_capacity; C=docs/results/category_coverage
CK=checkpoints/graspgf_primitive_wide_1592.pt
python -m graspgf_drake.score.train --data datasets/grasps/train.npz --val-fraction 0.1 --arch wide \
    --out $W/score_wide --epochs 100000 --batch-size 64 --max-steps 12000 --checkpoint-every 500 --val-every 5 \
    --threads ${THREADS:-2} --seed 0
python -m graspgf_drake.score.export $W/score_wide/best.pt $CK
cp $W/score_wide/loss.png checkpoints/graspgf_primitive_wide_1592_loss.png
for set in "first --objects 40" "fresh --objects-from 40"; do
  name=${set%% *}
  for p in nocoll:primitive:nocoll timed:primitive_timed; do
    python -m graspgf_drake.evaluate --policies ${p#*:} --checkpoint $CK --splits seen_unseen unseen_category \
        ${set#* } --seeds 0 --rounds 2 --workers 2 --no-progress --out $B/${name}_${p%%:*}
  done
done
# The default primitive's records of the same episodes (made by earlier sessions; see docs/results_log.md).
python -m graspgf_drake.evaluation.compare $B/first_timed:primitive_timed docs/results:primitive_timed \
    --allow-unpaired --markdown $B/compare_first_timed.md
python -m graspgf_drake.evaluation.compare $B/first_nocoll:primitive:nocoll \
    $C/first_nocoll_default:primitive:nocoll --markdown $B/compare_first_nocoll.md
python -m graspgf_drake.evaluation.compare $B/fresh_timed:primitive_timed \
    docs/results/fresh/main:primitive_timed --allow-unpaired --markdown $B/compare_fresh_timed.md
python -m graspgf_drake.evaluation.compare $B/fresh_nocoll:primitive:nocoll \
    $C/fresh_nocoll_default:primitive:nocoll --allow-unpaired --markdown $B/compare_fresh_nocoll_unseen.md
python -m graspgf_drake.evaluation.compare $B/fresh_nocoll:primitive:nocoll \
    $C/fresh_nocoll_default_seen:primitive:nocoll --allow-unpaired --markdown $B/compare_fresh_nocoll_seen.md
# E (PLAN.md addendum): the 'fine' network (twice the SA centres), the default's step count (the session's run
# reached it: the amendment's stop by time was not needed), as primitive:nocoll on both sets.
CE=checkpoints/graspgf_primitive_fine_1592.pt
python -m graspgf_drake.score.train --data datasets/grasps/train.npz --val-fraction 0.1 --arch fine \
    --out $W/score_fine --epochs 100000 --batch-size 64 --max-steps ${E_STEPS:-8553} --checkpoint-every 500 \
    --val-every 5 --threads ${THREADS:-2} --seed 0
python -m graspgf_drake.score.export $W/score_fine/best.pt $CE
cp $W/score_fine/loss.png checkpoints/graspgf_primitive_fine_1592_loss.png
for set in "first --objects 40" "fresh --objects-from 40"; do
  python -m graspgf_drake.evaluate --policies primitive:nocoll --checkpoint $CE --splits seen_unseen unseen_category \
      ${set#* } --seeds 0 --rounds 2 --workers 2 --no-progress --out $B/E_${set%% *}_nocoll
done
python -m graspgf_drake.evaluation.compare $B/E_first_nocoll:primitive:nocoll \
    $C/first_nocoll_default:primitive:nocoll --markdown $B/compare_E_first_nocoll.md
python -m graspgf_drake.evaluation.compare $B/E_fresh_nocoll:primitive:nocoll \
    $C/fresh_nocoll_default:primitive:nocoll --allow-unpaired --markdown $B/compare_E_fresh_nocoll_unseen.md
python -m graspgf_drake.evaluation.compare $B/E_fresh_nocoll:primitive:nocoll \
    $C/fresh_nocoll_default_seen:primitive:nocoll --allow-unpaired --markdown $B/compare_E_fresh_nocoll_seen.md
