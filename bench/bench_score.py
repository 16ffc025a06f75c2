"""Benchmark of the GraspGF score network (default config) on this machine.

Reports: parameter count, primitive-action latency p50/p95 over 1000 batch-1 calls (eager
``primitive_action`` and the TorchScript ``PrimitivePolicy``), batch-64 throughput, training
samples/s, checkpoint size, and (``--encodings``) raw vs sin/cos joint encoding on a tiny data set.

    python bench/bench_score.py [--threads 1] [--device cpu|cuda] [--encodings]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from graspgf_drake.score.primitive import PrimitivePolicy, primitive_action
from graspgf_drake.score.score_net import ScoreNet, ScoreNetConfig
from graspgf_drake.score.synthetic import make_dataset
from graspgf_drake.score.train import TrainConfig, evaluate, train, _Tensors


def _times(fn, n: int, warmup: int = 50) -> np.ndarray:
    for _ in range(warmup):
        fn()
    ts = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    return ts


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--device", default="cpu")
    p.add_argument("--calls", type=int, default=1000)
    p.add_argument("--train-steps", type=int, default=30)
    p.add_argument("--encodings", action="store_true", help="also compare raw vs sincos joint encoding")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    dev = torch.device(a.device)
    torch.manual_seed(0)
    model = ScoreNet().to(dev).eval()
    print(f"device {dev}, threads {a.threads}, params {sum(q.numel() for q in model.parameters()):,}")

    ds = make_dataset(8, 64, seed=0)
    cloud, q = ds.clouds[0], ds.joints
    pos, quat = ds.wrist_pos, ds.wrist_quat
    policy = PrimitivePolicy(model)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    for name, fn in (("eager primitive_action", lambda: primitive_action(model, q[0], cloud, pos[0], quat[0])),
                     ("jit PrimitivePolicy", lambda: policy(q[0], cloud, pos[0], quat[0]))):
        ts = _times(lambda: (fn(), sync()), a.calls) * 1e3
        print(f"batch 1  {name:24s} p50 {np.percentile(ts, 50):.3f} ms  p95 {np.percentile(ts, 95):.3f} ms  "
              f"mean {ts.mean():.3f} ms")
    for name, fn in (("eager primitive_action", lambda: primitive_action(model, q[:64], cloud, pos[:64], quat[:64])),
                     ("jit PrimitivePolicy", lambda: policy(q[:64], cloud, pos[:64], quat[:64]))):
        ts = _times(lambda: (fn(), sync()), max(50, a.calls // 10), warmup=10)
        print(f"batch 64 {name:24s} {64 / np.median(ts):,.0f} actions/s ({np.median(ts) * 1e3:.2f} ms per call)")

    with tempfile.TemporaryDirectory() as tmp:
        cfg = TrainConfig(out=Path(tmp), batch_size=64, max_steps=a.train_steps, checkpoint_every=0, progress=False,
                          device=a.device)
        res = train(cfg, ds)
        print(f"training (default config, batch 64): {res.samples_per_s:,.0f} samples/s "
              f"({res.samples_per_s / 64:.1f} steps/s)")
        print(f"checkpoint (model + EMA + Adam + RNG): {res.checkpoint.stat().st_size / 2**20:.1f} MB")

    if a.encodings:
        from graspgf_drake.score.pointnet2 import PointNet2Config, SAConfig
        tiny = dict(pointnet=PointNet2Config(n_points=128, sa=(SAConfig(32, 0.04, 8, (16, 32)),
                                                              SAConfig(8, 0.08, 8, (32, 64))), global_mlp=(64, 128)),
                    joint_hidden=64, joint_dim=128, time_dim=64, fusion=(128,))
        tr = make_dataset(4, 32, seed=0)  # fit on the tiny data, scored with a fixed noise draw
        for enc in ("raw", "sincos"):
            losses = []
            for seed in (0, 1, 2):
                with tempfile.TemporaryDirectory() as tmp:
                    mc = ScoreNetConfig(joint_encoding=enc, **tiny)
                    r = train(TrainConfig(out=Path(tmp), batch_size=32, lr=2e-3, ema=0.95, seed=seed,
                                          max_steps=800, checkpoint_every=0, progress=False, model=mc), tr)
                    losses.append(evaluate(r.ema_model, _Tensors(tr, mc, r.ema_model.device),
                                           seed=100 + seed))
            print(f"joint encoding {enc:6s}: DSM loss after 800 steps (3 seeds) {np.mean(losses):.3f} "
                  f"+- {np.std(losses):.3f}")


if __name__ == "__main__":
    main()
