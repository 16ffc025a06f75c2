#!/bin/bash
# Sixteenth session: every committed 1/120 s run on the objects no evaluation used (docs/results/fresh/PLAN.md).
# Resumable: run it again after a kill; each evaluation skips the episodes it has.
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
F=docs/results/fresh
C="--splits seen_unseen unseen_category --objects-from 40 --seeds 0 --rounds 2 --workers 2 --no-progress"
python -m graspgf_drake.evaluate --policies primitive_timed ilad residual ppo no_residual no_scale ppo_goal primitive scripted \
  --checkpoint residual=checkpoints/residual_120_warm120/policy.pt ppo=checkpoints/residual_120_ppo/policy.pt \
  ilad=checkpoints/residual_120_ilad_decay098/policy.pt no_residual=checkpoints/residual_120_no_residual/policy.pt \
  no_scale=checkpoints/residual_120_no_scale/policy.pt ppo_goal=checkpoints/residual_120_ppo_goal/policy.pt \
  $C --out $F/main
for spec in ilad:residual_120_ilad98_s2 ilad:residual_120_ilad98_s1 residual:residual_120_warm120_s1 \
    residual:residual_120_warm120_s2 residual:residual_120_warm120_s3 residual:residual_120_warm residual:residual_120_warm_s1 \
    ppo:residual_120_ppo_s1 ppo:residual_120_ppo_s2 ppo:residual_120_ppo_s3 ppo:residual_120_ppo_s4 \
    no_residual:residual_120_no_residual_s1 no_residual:residual_120_no_residual_s2 no_scale:residual_120_no_scale_s1 \
    ppo_goal:residual_120_ppo_goal_s1; do
  pol=${spec%%:*}; run=${spec#*:}
  python -m graspgf_drake.evaluate --policies $pol --checkpoint $pol=checkpoints/$run/policy.pt $C --out $F/$run
done

