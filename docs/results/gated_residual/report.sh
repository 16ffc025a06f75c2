#!/bin/bash
# Eighteenth session (docs/results/gated_residual/PLAN.md): on each set, the four warm120 full-method runs ungated
# (`residual`) and gated (`residual_timed`, G), the runs trained with the gate (T, checkpoints/residual_120_gated, _s1-_s3,
# where evaluated), C (the T actors trained 50k agent steps more, checkpoints/residual_120_gated_plus50k*) and the
# time-gated primitive: runs tables (G2, T1 over runs), each run paired against the gate
# (G3, T2) and the failure modes summed over runs (G1), in runs_first/runs.md and runs_fresh/runs.md. PPO (5 runs) and
# ILAD (3) ride along for context (not in the plan): the issue's target is the full method above PPO on every split.
# TB (twentieth session): the blind actor trained with the gate, checkpoints/residual_120_gated_blind*.
# Then (twentieth session) training_signal_first/ and _fresh/: the training signals of the eight runs trained with the gate
# against their evaluated success.
# Twenty-first session: the scripted closer (privileged J*) rides along too, every table gets the success per object
# category (`--categories`), and training_signal_with_blind_first/ and _fresh/ add TB's four runs to the training signals.
set -e
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
B=docs/results/gated_residual
T_RUNS=(residual_120_gated residual_120_gated_s1 residual_120_gated_s2 residual_120_gated_s3)
C_RUNS=($(cd checkpoints && ls -d residual_120_gated_plus50k* 2>/dev/null))   # nineteenth and twentieth sessions
TB_RUNS=($(cd checkpoints && ls -d residual_120_gated_blind* 2>/dev/null))    # twentieth session
for set in first fresh; do
  # the ungated runs' and the gate's evaluations: s0 and the gate in one folder, s1-s3 beside it
  if [ $set = first ]; then base=docs/results; main=docs/results; else base=docs/results/fresh; main=$base/main; fi
  runs=($main)
  for s in 1 2 3; do runs+=($base/residual_120_warm120_s$s); done
  args=()
  for r in "${runs[@]}"; do args+=("ours (full)=$r:residual"); done
  for run in residual_120_warm120 residual_120_warm120_s1 residual_120_warm120_s2 residual_120_warm120_s3; do
    [ -f $B/$set/$run/results.md ] && args+=("ours, gate at tick 25 (no training)=$B/$set/$run:residual_timed")
  done
  for run in "${T_RUNS[@]}"; do
    [ -f $B/$set/$run/results.md ] && args+=("ours, trained with the gate=$B/$set/$run:residual")
  done
  for run in "${C_RUNS[@]}"; do
    [ -f $B/$set/$run/results.md ] && args+=("ours, trained with the gate, +50k=$B/$set/$run:residual")
  done
  for run in "${TB_RUNS[@]}"; do
    [ -f $B/$set/$run/results.md ] && args+=("ours, blind actor, trained with the gate=$B/$set/$run:residual")
  done
  args+=("PPO=$main:ppo"); for s in 1 2 3 4; do args+=("PPO=$base/residual_120_ppo_s$s:ppo"); done
  args+=("ILAD=$main:ilad"); for s in 1 2; do args+=("ILAD=$base/residual_120_ilad98_s$s:ilad"); done
  args+=("time-gated primitive=$main:primitive_timed")
  args+=("scripted closer (privileged J*)=$main:scripted")   # twenty-first session: the ceiling, per category
  python -m graspgf_drake.evaluation.runs "${args[@]}" --against "time-gated primitive" --categories --out $B/runs_$set \
      > /dev/null
  # C1: each continued run paired with the T actor it continued (the same seed)
  rm -f $B/runs_$set/c_vs_t.md
  for run in "${C_RUNS[@]}"; do
    t=${run/_plus50k/}
    [ -f $B/$set/$run/results.md ] && python -m graspgf_drake.evaluation.compare $B/$set/$run:residual $B/$set/$t:residual \
        >> $B/runs_$set/c_vs_t.md
  done
  # over the eight runs trained with the gate (T and C), does a run's training signal predict its evaluated success?
  # (training windows of 10 000 agent steps: C's first window is its T actor, frozen)
  args=()
  for run in "${T_RUNS[@]}" "${C_RUNS[@]}"; do
    [ -f $B/$set/$run/results.md ] && args+=("$B/$set/$run:residual=checkpoints/$run")
  done
  python -m graspgf_drake.evaluation.training_signal "${args[@]}" --window 10000 --out $B/training_signal_$set > /dev/null
  # twenty-first session: the same over all twelve runs trained with the gate (T, C and the blind actor's TB)
  for run in "${TB_RUNS[@]}"; do
    [ -f $B/$set/$run/results.md ] && args+=("$B/$set/$run:residual=checkpoints/$run")
  done
  python -m graspgf_drake.evaluation.training_signal "${args[@]}" --window 10000 --out $B/training_signal_with_blind_$set \
      > /dev/null
done
