#!/bin/bash
# Sixteenth session: the runs table and the replication over the fresh objects (docs/results/fresh/PLAN.md).
set -e
cd "$(dirname "$0")/../../.." && source .venv/bin/activate
F=docs/results/fresh
# label|first-40 evaluation|fresh folder:method
L=(
"ours (full)|docs/results:residual|$F/main:residual"
"ours (full)|docs/results/residual_120_warm120_s1:residual|$F/residual_120_warm120_s1:residual"
"ours (full)|docs/results/residual_120_warm120_s2:residual|$F/residual_120_warm120_s2:residual"
"ours (full)|docs/results/residual_120_warm120_s3:residual|$F/residual_120_warm120_s3:residual"
"ours (full)|docs/results/episodes.replaced.jsonl:residual#5400c303|$F/residual_120_warm:residual"
"ours (full)|docs/results/residual_120_warm_s1:residual|$F/residual_120_warm_s1:residual"
"ours w/o a^r|docs/results:no_residual|$F/main:no_residual"
"ours w/o a^r|docs/results/residual_120_no_residual_s1:no_residual|$F/residual_120_no_residual_s1:no_residual"
"ours w/o a^r|docs/results/residual_120_no_residual_s2:no_residual|$F/residual_120_no_residual_s2:no_residual"
"PPO|docs/results:ppo|$F/main:ppo"
"PPO|docs/results/residual_120_ppo_s1:ppo|$F/residual_120_ppo_s1:ppo"
"PPO|docs/results/residual_120_ppo_s2:ppo|$F/residual_120_ppo_s2:ppo"
"PPO|docs/results/residual_120_ppo_s3:ppo|$F/residual_120_ppo_s3:ppo"
"PPO|docs/results/residual_120_ppo_s4:ppo|$F/residual_120_ppo_s4:ppo"
"ILAD|docs/results:ilad|$F/main:ilad"
"ILAD|docs/results/residual_120_ilad98_s1:ilad|$F/residual_120_ilad98_s1:ilad"
"ILAD|docs/results/residual_120_ilad98_s2:ilad|$F/residual_120_ilad98_s2:ilad"
"ours w/o a^s|docs/results:no_scale|$F/main:no_scale"
"ours w/o a^s|docs/results/residual_120_no_scale_s1:no_scale|$F/residual_120_no_scale_s1:no_scale"
"PPO(Goal)|docs/results:ppo_goal|$F/main:ppo_goal"
"PPO(Goal)|docs/results/residual_120_ppo_goal_s1:ppo_goal|$F/residual_120_ppo_goal_s1:ppo_goal"
)
R=(); P=()
for x in "${L[@]}"; do
  IFS='|' read -r lab first second <<< "$x"
  d=${second%%:*}
  [ -f "$d/episodes.jsonl" ] || continue
  R+=("$lab=$second"); P+=("$lab=$first,$second")
done
R+=("time-gated primitive (no learning)=$F/main:primitive_timed" "a^p every tick (no learning)=$F/main:primitive"
    "scripted closer (privileged J*)=$F/main:scripted")
python -m graspgf_drake.evaluation.runs "${R[@]}" --out $F/runs > /dev/null
python -m graspgf_drake.evaluation.replication "${P[@]}" --out $F/replication > /dev/null
echo "runs: ${#R[@]}, pairs: ${#P[@]}"
