#!/bin/bash
# W of PLAN.md: the 'wide' score network trained as the default primitive was (same data, split, seed, batch),
# exported, then run as primitive:nocoll and primitive_timed on both evaluation sets, and paired with the default
# primitive's records of the same episodes. W=/tmp/rl5 by default holds the training folder (scratch); the export
# lands in checkpoints/. Every step resumes: rerunning after a kill continues where it stopped.
set -e
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
W=${W:-/tmp/rl5}; source docs/results/primitive_capacity/common.sh   # B, C, evaluate_sets, pair_*
CK=checkpoints/graspgf_primitive_wide_1592.pt
train_as_default wide $W/score_wide 12000
python -m graspgf_drake.score.export $W/score_wide/best.pt $CK
cp $W/score_wide/loss.png checkpoints/graspgf_primitive_wide_1592_loss.png
evaluate_sets primitive:nocoll $CK "" nocoll
evaluate_sets primitive_timed $CK "" timed
pair_timed ""
pair_nocoll ""
# E (PLAN.md addendum): the 'fine' network (twice the SA centres), the default's step count (the session's run
# reached it: the amendment's stop by time was not needed), as primitive:nocoll on both sets.
CE=checkpoints/graspgf_primitive_fine_1592.pt
train_as_default fine $W/score_fine ${E_STEPS:-8553}
python -m graspgf_drake.score.export $W/score_fine/best.pt $CE
cp $W/score_fine/loss.png checkpoints/graspgf_primitive_fine_1592_loss.png
evaluate_sets primitive:nocoll $CE E_ nocoll
pair_nocoll E_
