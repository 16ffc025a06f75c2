#!/bin/bash
# L of PLAN.md (addendum L): the default primitive's training command run 3.5x longer (30 000 steps), its LAST
# checkpoint exported (the longest fit, not the validation minimum), probed without physics, then run as
# primitive:nocoll on both evaluation sets and paired with the default's records of the same episodes.
# W=/tmp/rl6 by default holds the training folder (scratch); training resumes after a kill. L_STEPS overrides the
# step count. The session's 19 000-step records (L19k_*: primitive:nocoll, both sets) came from this run's last.pt
# at step 19 000, exported by hand (not kept); the training command below with --max-steps 19000 and another --out
# reproduces it (the run is deterministic: its validation minimum equals the default's, step for step).
set -e
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
W=${W:-/tmp/rl6}; B=docs/results/primitive_capacity; C=docs/results/category_coverage
CL=checkpoints/graspgf_primitive_long_1592.pt
python -m graspgf_drake.score.train --data datasets/grasps/train.npz --val-fraction 0.1 --arch small \
    --out $W/score_long --epochs 100000 --batch-size 64 --max-steps ${L_STEPS:-30000} --checkpoint-every 500 \
    --val-every 5 --threads ${THREADS:-2} --seed 0
python -m graspgf_drake.score.export $W/score_long/last.pt $CL
cp $W/score_long/loss.png checkpoints/graspgf_primitive_long_1592_loss.png
python $B/probe.py checkpoints/graspgf_primitive_1592.pt $CL | tee $B/probe_long.txt
for set in "first --objects 40" "fresh --objects-from 40"; do
  python -m graspgf_drake.evaluate --policies primitive:nocoll --checkpoint $CL --splits seen_unseen unseen_category \
      ${set#* } --seeds 0 --rounds 2 --workers 2 --no-progress --out $B/L_${set%% *}_nocoll
done
python -m graspgf_drake.evaluation.compare $B/L_first_nocoll:primitive:nocoll \
    $C/first_nocoll_default:primitive:nocoll --markdown $B/compare_L_first_nocoll.md
python -m graspgf_drake.evaluation.compare $B/L_fresh_nocoll:primitive:nocoll \
    $C/fresh_nocoll_default:primitive:nocoll --allow-unpaired --markdown $B/compare_L_fresh_nocoll_unseen.md
python -m graspgf_drake.evaluation.compare $B/L_fresh_nocoll:primitive:nocoll \
    $C/fresh_nocoll_default_seen:primitive:nocoll --allow-unpaired --markdown $B/compare_L_fresh_nocoll_seen.md
# L2 (PLAN.md addendum L2, exploratory): L as primitive_timed on both sets, paired with the default's records.
for set in "first --objects 40" "fresh --objects-from 40"; do
  python -m graspgf_drake.evaluate --policies primitive_timed --checkpoint $CL --splits seen_unseen unseen_category \
      ${set#* } --seeds 0 --rounds 2 --workers 2 --no-progress --out $B/L_${set%% *}_timed
done
python -m graspgf_drake.evaluation.compare $B/L_first_timed:primitive_timed docs/results:primitive_timed \
    --allow-unpaired --markdown $B/compare_L_first_timed.md
python -m graspgf_drake.evaluation.compare $B/L_fresh_timed:primitive_timed docs/results/fresh/main:primitive_timed \
    --allow-unpaired --markdown $B/compare_L_fresh_timed.md
