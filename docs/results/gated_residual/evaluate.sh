#!/bin/bash
# Eighteenth session, G of docs/results/gated_residual/PLAN.md: the four committed warm120 full-method actors run as
# `residual_timed` (their action 0 before tick 25, primitive_timed's gate) on the fresh set (objects 40..) and then the
# first set (first 40 objects of each split), 1/960 s, seed 0, 2 rounds. Resumable: each evaluation skips the episodes
# it has. Arguments: run folders under checkpoints/ (default: the four warm120 runs); SETS="fresh first" by default.
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
B=docs/results/gated_residual
P=${POLICY:-residual_timed}
C="--policies $P --splits seen_unseen unseen_category --seeds 0 --rounds 2 --workers 2 --no-progress"
runs=("$@"); [ ${#runs[@]} -gt 0 ] || runs=(residual_120_warm120 residual_120_warm120_s1 residual_120_warm120_s2 residual_120_warm120_s3)
for set in ${SETS:-fresh first}; do
  for run in "${runs[@]}"; do
    if [ $set = fresh ]; then sel="--objects-from 40"; else sel="--objects 40"; fi
    python -m graspgf_drake.evaluate $C --checkpoint $P=checkpoints/$run/policy.pt $sel --out $B/$set/$run
  done
done
