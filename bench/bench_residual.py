"""Benchmark of the residual policy (issue 17) on this machine.

1. Learner cost: forward + backward of the PPO loss (actor and critic through the shared PointNet)
   per minibatch of 64, for each named network (``cpu``: PointNet 3-64-128-256 on 256 points, the
   default; ``released``: 3-64-128-512-1024 on 1024 points), and the implied learner seconds per PPO
   iteration of ``--envs`` x 50 steps (2 epochs of minibatches of 64).
2. Policy tick at batch 1: a^p (the primitive, TorchScript) and the residual (observation vector +
   actor + composition, :class:`systems.residual_policy.ResidualPolicy`), p50 / p95 each and together
   (target: <= 2 ms together), for each of ``--tick-networks`` (``cpu_blind``'s actor skips the PointNet).
3. a^p batched over B envs (the VecEnv path), per call.

    python bench/bench_residual.py [--threads 1] [--calls 500]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # this checkout's packages, not an installed copy


def _times(fn, n: int, warmup: int = 20) -> np.ndarray:
    for _ in range(warmup):
        fn()
    ts = np.empty(n)
    for i in range(n):
        t = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t
    return ts


def _pct(ts) -> str:
    return f"p50 {1e3 * np.percentile(ts, 50):.3f} ms, p95 {1e3 * np.percentile(ts, 95):.3f} ms"


def learner(name: str, reps: int, envs: int) -> None:
    from graspgf_drake.residual.config import NETWORKS, ResidualConfig
    from graspgf_drake.residual.sb3_policy import make_policy
    cfg = ResidualConfig(network=NETWORKS[name])
    pol = make_policy(cfg).train()
    n_params = sum(p.numel() for p in pol.parameters())
    obs = torch.rand(64, cfg.obs_dim) * 2 - 1
    act = torch.randn(64, cfg.out_dim)

    def step():
        values, logp, _ = pol.evaluate_actions(obs, act)
        loss = -logp.mean() + 2.0 * values.pow(2).mean()
        pol.optimizer.zero_grad()
        loss.backward()
        pol.optimizer.step()

    ts = _times(step, reps, warmup=3)
    per_iter = 2 * int(np.ceil(envs * 50 / 64)) * np.median(ts)
    print(f"network {name:8s} ({cfg.network.points} pts, conv {(3,) + cfg.network.channels}, {n_params / 1e6:.2f} M params): "
          f"fwd+bwd+Adam per 64-minibatch {_pct(ts)}; learner {per_iter:.2f} s per iteration of {envs} envs x 50 steps")


def tick_latency(calls: int, networks: list[str]) -> None:
    from graspgf_drake import hand_description as hd
    from graspgf_drake.residual.config import NETWORKS, ResidualConfig
    from graspgf_drake.task.observation import Observation
    from systems.residual_policy import DEFAULT_PRIMITIVE, ResidualPolicy
    pols = {n: ResidualPolicy.at_initialisation(ResidualConfig(network=NETWORKS[n]), DEFAULT_PRIMITIVE) for n in networks}
    rng = np.random.default_rng(0)
    v = rng.normal(size=(1024, 3))
    cloud = 0.04 * v / np.linalg.norm(v, axis=1, keepdims=True) + np.array([0, 0, 0.05])
    pose = np.array([0, -0.12, 0.08, 0.7071068, 0.7071068, 0, 0])
    obs = Observation(joints=hd.open_hand(), underactuated=np.zeros(4), targets=hd.open_hand(), wrist_pose=pose,
                      wrist_history=np.tile(pose, (5, 1)), cloud=cloud, step=3)
    for pol in pols.values():
        pol.reset({"cloud": cloud})
    prim = next(iter(pols.values())).primitive

    def ap():
        return prim(obs.joints, obs.cloud, obs.wrist_pose[:3], obs.wrist_pose[3:])

    obs.primitive_action = np.asarray(ap()).reshape(-1)
    t_ap = _times(ap, calls)
    print(f"batch 1: a^p {_pct(t_ap)}")
    for name, pol in pols.items():
        t_res = _times(lambda: pol(obs), calls)

        def both():
            obs.primitive_action = np.asarray(ap()).reshape(-1)
            return pol(obs)

        t_both = _times(both, calls)
        print(f"batch 1, network {name}: residual {_pct(t_res)}; a^p + residual {_pct(t_both)} (target <= 2 ms)")
    for b in (2, 8, 16):
        clouds = np.repeat(cloud[None], b, 0) + rng.normal(scale=1e-3, size=(b, 1, 3))
        joints, poses = np.tile(obs.joints, (b, 1)), np.tile(pose, (b, 1))
        t = _times(lambda: prim(joints, clouds, poses[:, :3], poses[:, 3:]), max(20, calls // 10), warmup=3)
        print(f"a^p batched over {b:2d} envs (eager, clouds fixed per episode): {_pct(t)} per call, "
              f"{1e3 * np.median(t) / b:.3f} ms per env")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--calls", type=int, default=500)
    ap.add_argument("--reps", type=int, default=20, help="minibatches per network")
    ap.add_argument("--envs", type=int, default=100, help="envs per PPO iteration for the per-iteration estimate")
    ap.add_argument("--networks", nargs="+", default=["cpu", "small", "released"], help="networks whose learner is timed")
    ap.add_argument("--tick-networks", nargs="+", default=["cpu", "cpu_blind"], help="networks whose policy tick is timed")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} thread(s)")
    for name in args.networks:
        learner(name, args.reps, args.envs)
    tick_latency(args.calls, args.tick_networks)


if __name__ == "__main__":
    main()
