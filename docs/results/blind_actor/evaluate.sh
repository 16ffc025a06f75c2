#!/bin/bash
# Seventeenth session: each blind-actor run (docs/results/blind_actor/PLAN.md) on the first set (first 40 objects of
# each split) and on the fresh set (objects 40..), 1/960 s, seed 0, 2 rounds. Resumable: each evaluation skips the
# episodes it has. Arguments: the run folders under checkpoints/ (default: every residual_120_blind*).
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
B=docs/results/blind_actor
C="--policies residual --splits seen_unseen unseen_category --seeds 0 --rounds 2 --workers 2 --no-progress"
runs=("$@"); [ ${#runs[@]} -gt 0 ] || runs=($(cd checkpoints && ls -d residual_120_blind*))
for run in "${runs[@]}"; do
  python -m graspgf_drake.evaluate $C --checkpoint residual=checkpoints/$run/policy.pt --objects 40 --out $B/first/$run
  python -m graspgf_drake.evaluate $C --checkpoint residual=checkpoints/$run/policy.pt --objects-from 40 --out $B/fresh/$run
done
