#!/bin/bash
# Seventeenth session: the blind-actor runs against the full method's four warm120 runs and the time-gated primitive,
# on the first set and on the fresh set (docs/results/blind_actor/PLAN.md: B1 over runs, B2 paired).
set -e
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
B=docs/results/blind_actor
F=docs/results/fresh
blind=($(cd checkpoints && ls -d residual_120_blind*))
first=("ours (full)=docs/results:residual")
fresh=("ours (full)=$F/main:residual")
for s in 1 2 3; do
  first+=("ours (full)=docs/results/residual_120_warm120_s$s:residual"); fresh+=("ours (full)=$F/residual_120_warm120_s$s:residual")
done
for run in "${blind[@]}"; do
  [ -f $B/first/$run/results.md ] && first+=("ours, blind actor=$B/first/$run:residual")
  [ -f $B/fresh/$run/results.md ] && fresh+=("ours, blind actor=$B/fresh/$run:residual")
done
first+=("time-gated primitive (no learning)=docs/results:primitive_timed")
fresh+=("time-gated primitive (no learning)=$F/main:primitive_timed")
python -m graspgf_drake.evaluation.runs "${first[@]}" --out $B/runs_first > /dev/null
python -m graspgf_drake.evaluation.runs "${fresh[@]}" --out $B/runs_fresh > /dev/null
{
echo "B2: each blind run against the time-gated primitive (paired; only this / only the gate)"
for run in "${blind[@]}"; do
  for set in first fresh; do
    [ -f $B/$set/$run/results.md ] || continue
    gate=$([ $set = first ] && echo docs/results:primitive_timed || echo $F/main:primitive_timed)
    echo "$run $set:"; python -m graspgf_drake.evaluation.compare $B/$set/$run:residual $gate | grep "^| " | tail -n +2
  done
done
} > $B/paired_vs_gate.txt
python docs/results/blind_actor/failures.py > /dev/null
