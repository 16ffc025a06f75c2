#!/bin/bash
# L of PLAN.md (addendum L): the default primitive's training command run 3.5x longer (30 000 steps), its LAST
# checkpoint exported (the longest fit, not the validation minimum), probed without physics, then run as
# primitive:nocoll on both evaluation sets and paired with the default's records of the same episodes.
# W=/tmp/rl6 by default holds the training folder (scratch); training resumes after a kill. L_STEPS overrides the
# step count. The session's 19 000-step records (L19k_*: primitive:nocoll, both sets) came from this run's last.pt
# at step 19 000, exported by hand (not kept); `train_as_default small DIR 19000` (common.sh) with another DIR
# reproduces it (the run is deterministic: its validation minimum equals the default's, step for step).
set -e
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
W=${W:-/tmp/rl6}; source docs/results/primitive_capacity/common.sh   # B, C, evaluate_sets, pair_*
CL=checkpoints/graspgf_primitive_long_1592.pt
train_as_default small $W/score_long ${L_STEPS:-30000}
python -m graspgf_drake.score.export $W/score_long/last.pt $CL
cp $W/score_long/loss.png checkpoints/graspgf_primitive_long_1592_loss.png
python $B/probe.py checkpoints/graspgf_primitive_1592.pt $CL | tee $B/probe_long.txt
evaluate_sets primitive:nocoll $CL L_ nocoll
pair_nocoll L_
# L2 (PLAN.md addendum L2, exploratory): L as primitive_timed on both sets, paired with the default's records.
evaluate_sets primitive_timed $CL L_ timed
pair_timed L_
