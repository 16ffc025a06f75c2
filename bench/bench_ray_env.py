"""Ray workers vs subprocesses (issue 12): agent steps/s of SubprocVecEnv and RayVecEnv, same factory.

    python bench/bench_ray_env.py --grasps datasets/grasps/train.npz [--workers 2] [--episodes 2]
                                  [--rounds 2] [--config step-4ms] [--ray-address auto]

Both vector envs are built from the same picklable factory (systems.grasp_env.make_env_fn: GraspEnv
on the grasp file, the configuration's Scenario) and driven by the same scripted closing action
(bench/bench_rollouts.py ``closing_action``, goals from each episode's reset info), episodes with
their lift test. They are timed in turn, A B A B, in the same run, so machine load hits both alike;
the load average is printed beside the numbers. Start-up (Ray, actors, Diagrams) is excluded: each
env runs one warm-up episode per object first.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_rollouts import CONFIGS, closing_action  # noqa: E402


def run_episodes(venv, episodes: int, horizon: int) -> tuple[int, float]:
    """``episodes`` episodes per worker (all workers in step: every episode has ``horizon`` ticks)."""
    n = venv.num_envs
    obs = venv.reset()
    goals = [venv.reset_infos[i]["goal_joints"] for i in range(n)]
    steps, t0 = 0, time.perf_counter()
    for _ in range(episodes):
        for k in range(horizon):
            act = np.stack([closing_action(goals[i], obs["joints"][i], k, horizon=horizon) for i in range(n)])
            obs, _, done, _ = venv.step(act)
            steps += n
            for i in np.flatnonzero(done):
                goals[i] = venv.reset_infos[i]["goal_joints"]
    return steps, time.perf_counter() - t0


def _close(venv) -> None:
    """Close even after a failed step: SubprocVecEnv.close() waits for every pending reply, and a
    worker that crashed sends none (it would hang), so its processes are terminated instead."""
    procs = getattr(venv, "processes", None)
    if procs is not None and venv.waiting:
        for p in procs:
            p.terminate()
        venv.closed = True
        return
    venv.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--grasps", default="datasets/grasps/train.npz")
    ap.add_argument("--cache-dir", default=".cache/objects")
    ap.add_argument("--objects", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=2, help="episodes per worker, backend and round")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--config", default="step-2ms", choices=list(CONFIGS))
    ap.add_argument("--ray-address", default=None, help="a Ray cluster to use instead of a local Ray")
    args = ap.parse_args()

    from graspgf_drake.grasps.dataset import load
    from graspgf_drake.objects import ObjectLibrary
    from graspgf_drake.scenario import Scenario
    from systems.grasp_env import make_env_fn
    from systems.vec_envs import make_vec_env

    ds = load(args.grasps)
    names = [str(n) for n in ds.object_names[:args.objects]]
    lib = ObjectLibrary(cache_dir=args.cache_dir)
    for n in names:  # build (or read) every object here, so workers do not race on the cache
        lib.get(n)
    scenario = Scenario(**CONFIGS[args.config])
    horizon = scenario.task.horizon
    fns = [make_env_fn(args.grasps, names, args.cache_dir, seed=i, scenario=scenario,
                       pattern_split="test", mix_patterns=False) for i in range(args.workers)]
    load0 = os.getloadavg()
    t_build = time.perf_counter()
    envs = {"subproc": make_vec_env(fns, backend="subproc")}
    envs["ray"] = make_vec_env(fns, backend="ray", ray_address=args.ray_address)
    build_s = time.perf_counter() - t_build
    total = {k: [0, 0.0] for k in envs}
    loads = [load0]
    try:
        for venv in envs.values():  # warm-up: every worker meets its objects' Diagrams
            run_episodes(venv, len(names), horizon)
        for _ in range(args.rounds):
            for k, venv in envs.items():
                n, t = run_episodes(venv, args.episodes, horizon)
                total[k][0] += n
                total[k][1] += t
                loads.append(os.getloadavg())
    finally:
        for venv in envs.values():
            _close(venv)
    rate = {k: n / t for k, (n, t) in total.items()}
    print(f"{args.config}, {args.workers} workers, {len(names)} objects, {horizon}-tick episodes with the lift "
          f"test; {total['subproc'][0]} agent steps per backend over {args.rounds} rounds "
          f"(start-up of both {build_s:.0f} s, not timed)")
    print(f"{'backend':10s} {'agent steps/s':>14s} {'x subproc':>10s}")
    for k in envs:
        print(f"{k:10s} {rate[k]:14.1f} {rate[k] / rate['subproc']:10.2f}")
    la = np.array(loads)
    print(f"load average (1 min) during the run: {la[:, 0].min():.2f}..{la[:, 0].max():.2f} "
          f"on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
