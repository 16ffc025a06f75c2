"""Agent steps per second of the gym environment, one process and vectorised over processes.

    python bench/bench_env.py --grasps data/grasps/train.npz [--episodes 4] [--workers 2]

Runs whole episodes (50 agent steps, then the lift test, whose simulated time is part of the last
step) with a scripted closing policy so the hand is in contact with the object during the last
ticks, and prints agent steps/s for a single GraspEnv and for a gymnasium AsyncVectorEnv with one
Drake Diagram per worker process. Compare numbers only within one run: the machine is noisy.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps.dataset import load
from graspgf_drake.task.action import ACTION_SCALE


def closing_action(goal: np.ndarray, joints_normalised: np.ndarray, step: int) -> np.ndarray:
    """The scripted baseline in action space: close towards the goal over the last 25 ticks."""
    if step < 25:
        return np.zeros(18, np.float32)
    q = hd.denormalise_joints(joints_normalised)
    return np.clip((goal - q) / (ACTION_SCALE * max(50 - step, 1)), -1, 1).astype(np.float32)


def run_single(env, episodes: int) -> float:
    steps, t0 = 0, time.perf_counter()
    for e in range(episodes):
        obs, info = env.reset(seed=e)
        for k in range(50):
            obs, r, term, trunc, info2 = env.step(closing_action(info["goal_joints"], obs["joints"], k))
            steps += 1
    return steps / (time.perf_counter() - t0)


def run_vector(fns, episodes_per_worker: int) -> float:
    from gymnasium.vector import AsyncVectorEnv
    venv = AsyncVectorEnv(fns, context="spawn")
    try:
        venv.reset(seed=list(range(len(fns))))  # workers built and warm before timing
        steps, t0 = 0, time.perf_counter()
        for e in range(episodes_per_worker):
            obs, infos = venv.reset(seed=[1000 * e + i for i in range(len(fns))])
            goals = np.stack(infos["goal_joints"])
            for k in range(50):
                act = np.stack([closing_action(goals[i], obs["joints"][i], k) for i in range(len(fns))])
                obs, r, term, trunc, infos2 = venv.step(act)
                steps += len(fns)
        return steps / (time.perf_counter() - t0)
    finally:
        venv.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grasps", default="data/grasps/train.npz")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--objects", type=int, default=2, help="use the first N objects of the grasp set")
    ap.add_argument("--cache-dir", default=".cache/objects")
    args = ap.parse_args()
    from graspgf_drake.objects import ObjectLibrary
    from systems.grasp_env import GraspEnv, make_env_fn
    ds = load(args.grasps)
    names = [str(n) for n in ds.object_names[:args.objects]]
    lib = ObjectLibrary(cache_dir=args.cache_dir)
    env = GraspEnv(ds, {n: lib.get(n) for n in names})
    env.reset(seed=0)
    single = run_single(env, args.episodes)
    print(f"single process: {single:.1f} agent steps/s ({1000 / single:.1f} ms per 25 ms step, lift included)")
    fns = [make_env_fn(args.grasps, names, args.cache_dir, seed=i) for i in range(args.workers)]
    vec = run_vector(fns, args.episodes)
    print(f"vectorised x{args.workers} (AsyncVectorEnv, spawn): {vec:.1f} agent steps/s "
          f"({vec / single:.2f}x the single process)")


if __name__ == "__main__":
    main()
