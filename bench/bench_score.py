"""Benchmark of the GraspGF score network variants (``small``, ``wide``, ``fine``, ``released``) on this machine.

Reports per variant: parameter count; a^p latency p50/p95 at batch 1 (eager ``primitive_action``,
``PrimitivePolicy`` with its folded trunk + TorchScript, and the trunk alone = an encoder-cache hit),
batch 16 and 64; training samples/s (batch 64). With ``--trajectories N``: a^p along N approach
trajectories (the task's wrist-trajectory sampler towards held-out grasp poses, 51 ticks, joints
interpolated open hand -> J*), with the encoder cache at several tolerances and with fewer SA
centres (same weights): hit rate, per-tick latency p50/p95 and the cosine between a^p and the exact
a^p (mean and 5th percentile). Use trained weights for the accuracy numbers (``--checkpoint-*``).

    python bench/bench_score.py [--threads 1] [--arch small wide released] [--trajectories 8 --data grasps.npz]
        [--checkpoint-small checkpoints/graspgf_primitive_1592.pt] [--checkpoint-wide W.pt]
        [--checkpoint-released out/released/best.pt]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's package, not an installed one

from graspgf_drake import hand_description as hd
from graspgf_drake.model_paths import PRIMITIVE_CHECKPOINT
from graspgf_drake.score.checkpoint import load_score_model
from graspgf_drake.score.primitive import PrimitivePolicy, primitive_action
from graspgf_drake.score.score_net import ARCHS, ScoreNet, arch_config
from graspgf_drake.score.synthetic import make_dataset
from graspgf_drake.score.train import TrainConfig, _Tensors, evaluate, train

CACHE_TOLERANCES = ((0.005, np.deg2rad(2.0)), (0.01, np.deg2rad(5.0)), (0.02, np.deg2rad(10.0)))


def _times(fn, n: int, warmup: int = 10) -> np.ndarray:
    for _ in range(warmup):
        fn()
    ts = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    return ts * 1e3


def _pct(ts) -> str:
    return f"p50 {np.percentile(ts, 50):7.3f} ms  p95 {np.percentile(ts, 95):7.3f} ms"


def _model(arch: str, checkpoint: str | None, dev) -> tuple[ScoreNet, str]:
    if checkpoint:
        model, cfg = load_score_model(checkpoint, device=dev)
        return model, f"weights {checkpoint}"
    torch.manual_seed(0)
    return ScoreNet(arch_config(arch)).to(dev).eval(), "random weights"


def fewer_centres(model: ScoreNet, centres: tuple[int, ...]) -> ScoreNet:
    """The same weights with fewer SA centres (MLP sizes do not depend on them)."""
    pn = model.cfg.pointnet
    sa = tuple(dataclasses.replace(s, n_centres=c) for s, c in zip(pn.sa, centres))
    cfg = dataclasses.replace(model.cfg, pointnet=dataclasses.replace(pn, sa=sa))
    m = ScoreNet(cfg).to(model.device)
    m.load_state_dict(model.state_dict())
    return m.eval()


def trajectories(ds, n: int, seed: int = 0):
    """n (cloud, wrist poses (T, 7), joints (T, 18)) approach episodes in the object frame."""
    from graspgf_drake.trajectories.patterns import load_default_patterns
    from graspgf_drake.trajectories.sampling import sample_wrist_trajectory
    from pydrake.common.eigen_geometry import Quaternion

    pats = load_default_patterns()
    rng = np.random.default_rng(seed)
    out = []
    for g in rng.choice(len(ds), size=min(n, len(ds)), replace=False):
        final = np.concatenate([ds.wrist_pos[g], ds.wrist_quat[g]])
        R = Quaternion(ds.wrist_quat[g] / np.linalg.norm(ds.wrist_quat[g])).rotation()
        tips = ds.wrist_pos[g] + R @ np.array([0.0, -0.03, 0.14])
        poses = sample_wrist_trajectory(rng, final, tips, pats.test, pats.rotation_change, mix=False, min_height=-10.0)
        w = np.linspace(0.0, 1.0, len(poses))[:, None]
        joints = (1 - w) * hd.open_hand()[None] + w * ds.joints[g][None]
        out.append((ds.clouds[ds.object_index[g]], poses, joints))
    return out


def run_episodes(policy: PrimitivePolicy, episodes) -> tuple[np.ndarray, np.ndarray]:
    """(a^p per tick (sum T, 18), latency per tick in ms)."""
    acts, ts = [], []
    for cloud, poses, joints in episodes:
        if hasattr(policy, "reset_cache"):
            policy.reset_cache()
        for pose, q in zip(poses, joints):
            t0 = time.perf_counter()
            a = policy(q, cloud, pose[:3], pose[3:])
            ts.append(time.perf_counter() - t0)
            acts.append(a[0])
    return np.asarray(acts), np.asarray(ts) * 1e3


def _cos(a, b) -> np.ndarray:
    return np.sum(a * b, 1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) + 1e-12)


def bench_arch(arch: str, a, dev, ds, episodes) -> None:
    model, src = _model(arch, getattr(a, f"checkpoint_{arch}"), dev)
    print(f"\n== {arch}: {sum(p.numel() for p in model.parameters()):,} parameters ({src}), "
          f"device {dev}, torch threads {torch.get_num_threads()}")
    cloud, q, pos, quat = ds.clouds[0], ds.joints, ds.wrist_pos, ds.wrist_quat
    policy = PrimitivePolicy(model)
    hit = PrimitivePolicy(model, encoder_cache=(1e9, 1e9))
    n1 = a.calls if arch != "released" else max(50, a.calls // 5)
    print(f"batch 1   eager primitive_action            {_pct(_times(lambda: primitive_action(model, q[0], cloud, pos[0], quat[0]), n1))}")
    print(f"batch 1   PrimitivePolicy (exact)           {_pct(_times(lambda: policy(q[0], cloud, pos[0], quat[0]), n1))}")
    print(f"batch 1   trunk only (encoder-cache hit)    {_pct(_times(lambda: hit(q[0], cloud, pos[0], quat[0]), a.calls))}")
    for b in (16, 64):
        n = max(5, (a.calls // 10) if arch != "released" else (a.calls // (20 if b == 16 else 80)))
        ts = _times(lambda: policy(q[:b], cloud, pos[:b], quat[:b]), n, warmup=2)
        print(f"batch {b:<3d} PrimitivePolicy (exact)           {_pct(ts)}  ({b / np.median(ts) * 1e3:,.0f} a^p/s)")

    if episodes:
        ref, ts = run_episodes(policy, episodes)
        print(f"trajectories: {len(episodes)} x {len(episodes[0][1])} ticks; exact per tick {_pct(ts)}")
        for tol in CACHE_TOLERANCES:
            pc = PrimitivePolicy(model, encoder_cache=tol)
            acts, ts = run_episodes(pc, episodes)
            c = _cos(acts, ref)
            print(f"  encoder cache {tol[0] * 1e3:4.0f} mm / {np.rad2deg(tol[1]):4.1f} deg: hit rate "
                  f"{pc.hits / max(pc.hits + pc.misses, 1):5.1%}, per tick {_pct(ts)}, cos(a^p, exact) mean "
                  f"{c.mean():.4f} p5 {np.percentile(c, 5):.4f}")
        pb = PrimitivePolicy(model, encoder_bf16=True)
        acts, ts = run_episodes(pb, episodes)
        c = _cos(acts, ref)
        print(f"  bf16 encoder: per tick {_pct(ts)}, cos(a^p, exact) mean {c.mean():.4f} p5 {np.percentile(c, 5):.4f}")
        pb = PrimitivePolicy(model, encoder_bf16=True, encoder_cache=CACHE_TOLERANCES[1])
        acts, ts = run_episodes(pb, episodes)
        c = _cos(acts, ref)
        print(f"  bf16 encoder + cache 10 mm / 5 deg: per tick {_pct(ts)}, cos(a^p, exact) mean {c.mean():.4f} "
              f"p5 {np.percentile(c, 5):.4f}")
        sa = [s.n_centres for s in model.cfg.pointnet.sa]
        for div in (2, 4):
            centres = tuple(max(1, s // div) for s in sa)
            pf = PrimitivePolicy(fewer_centres(model, centres))
            acts, ts = run_episodes(pf, episodes)
            c = _cos(acts, ref)
            print(f"  SA centres {centres} (same weights): per tick {_pct(ts)}, cos(a^p, exact) mean "
                  f"{c.mean():.4f} p5 {np.percentile(c, 5):.4f}")

    if a.train_steps:
        with tempfile.TemporaryDirectory() as tmp:
            tds = make_dataset(8, 64, seed=0)
            cfg = TrainConfig(out=Path(tmp), batch_size=64, max_steps=a.train_steps, checkpoint_every=0,
                              progress=False, device=str(dev), model=model.cfg)
            res = train(cfg, tds)
            print(f"training (batch 64, {a.train_steps} steps, incl. warm-up): {res.samples_per_s:,.1f} samples/s")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--device", default="cpu")
    p.add_argument("--arch", nargs="+", default=["small", "released"], choices=sorted(ARCHS))
    p.add_argument("--calls", type=int, default=500, help="batch-1 calls (released: a fifth)")
    p.add_argument("--train-steps", type=int, default=10)
    p.add_argument("--trajectories", type=int, default=0, help="approach episodes for the cache / centres accuracy")
    p.add_argument("--data", type=Path, help="grasp data set for the trajectories (default: synthetic)")
    for arch in sorted(ARCHS):  # --checkpoint-small (default: the committed primitive), --checkpoint-wide, ...
        given = "the committed primitive" if arch == "small" else "random weights"
        p.add_argument(f"--checkpoint-{arch}", default=str(PRIMITIVE_CHECKPOINT) if arch == "small" else None,
                       help=f"trained weights of the {arch!r} network (default: {given})")
    p.add_argument("--encodings", action="store_true", help="also compare raw vs sincos joint encoding (tiny net)")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    dev = torch.device(a.device)
    print(f"torch {torch.__version__}, {a.threads} thread(s), {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.2f}")
    ds = make_dataset(8, 64, seed=0)
    episodes = []
    if a.trajectories:
        from graspgf_drake.grasps.dataset import load
        episodes = trajectories(load(a.data) if a.data else ds, a.trajectories)
    for arch in a.arch:
        bench_arch(arch, a, dev, ds, episodes)

    if a.encodings:
        from graspgf_drake.score.pointnet2 import PointNet2Config, SAConfig
        from graspgf_drake.score.score_net import ScoreNetConfig
        tiny = dict(pointnet=PointNet2Config(n_points=128, sa=(SAConfig(32, 0.04, 8, (16, 32)),
                                                              SAConfig(8, 0.08, 8, (32, 64))), global_mlp=(64, 128)),
                    joint_hidden=64, joint_dim=128, time_dim=64, fusion=(128,))
        tr = make_dataset(4, 32, seed=0)  # fit on the tiny data, scored with a fixed noise draw
        for enc in ("raw", "sincos", "sincos36"):
            losses = []
            for seed in (0, 1, 2):
                with tempfile.TemporaryDirectory() as tmp:
                    mc = ScoreNetConfig(joint_encoding=enc, **tiny)
                    r = train(TrainConfig(out=Path(tmp), batch_size=32, lr=2e-3, ema=0.95, seed=seed,
                                          max_steps=800, checkpoint_every=0, progress=False, model=mc), tr)
                    losses.append(evaluate(r.ema_model, _Tensors(tr, mc, r.ema_model.device), seed=100 + seed))
            print(f"joint encoding {enc:8s}: DSM loss after 800 steps (3 seeds) {np.mean(losses):.3f} "
                  f"+- {np.std(losses):.3f} (sincos36: in its 36-D state, not comparable to the 18-D ones)")


if __name__ == "__main__":
    main()
