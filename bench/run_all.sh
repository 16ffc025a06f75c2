#!/usr/bin/env bash
# Runs every benchmark in sequence and keeps their output under out/bench/ (compare within a run).
set -uo pipefail
cd "$(dirname "$0")/.."
mkdir -p out/bench
GRASPS=${GRASPS:-data/grasps/train.npz}
run() { local name=$1; shift; echo "== $name: $*"; "$@" 2>&1 | tr '\r' '\n' | grep -v '%|' | tee "out/bench/$name.txt"; }
run station_step python bench/bench_station_step.py --grasps "$GRASPS" --steps 40
run env python bench/bench_env.py --grasps "$GRASPS" --episodes 3 --workers 2
run score python bench/bench_score.py --threads 1 --calls 1000
run score_2threads python bench/bench_score.py --threads 2 --calls 200
run deploy_latency python bench/bench_deploy_latency.py --ticks 400
