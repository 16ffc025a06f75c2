"""Denoising score-matching training of the GraspGF ScoreNet on a grasp data set.

``python -m graspgf_drake.score.train --data train.npz [--val val.npz | --val-fraction 0.1] --arch small|released --out DIR``

Validation: ``--val FILE``, or (default) a split of ``--data`` BY OBJECT: ``--val-fraction`` of the
objects (seeded by ``--seed``; at least one when there are two or more objects) and all their
grasps are held out, so no object is in both sets (a split by grasp would put other grasps of the
validation objects in training). The split is written to ``DIR/split.json``.

Adam (lr 2e-4), an EMA of the weights (decay 0.999; the EMA is what ``load_score_model`` returns),
gradient clipping at norm 1.0, a tqdm bar, ``DIR/loss.png`` and ``DIR/last.pt`` written every
``--checkpoint-every`` steps and when stopping (``--max-minutes``/``--max-steps``).

Reproducibility and resume: the data order of epoch e is ``randperm`` from a generator seeded with
(seed, e), and t / noise come from one torch.Generator whose state is checkpointed together with the
model, EMA, optimiser, torch/numpy/python RNG states, epoch, step and position in the epoch. A run
killed and restarted on the same DIR continues from the last checkpoint and ends with the same
parameters as an uninterrupted run (bit-identical on CPU).

No data augmentation: each object's cloud grouping is precomputed once (rigid invariance, see
pointnet2) and the conditioning is the exact (cloud, wrist pose) of every example.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import math
import random
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from graspgf_drake.grasps import dataset as gds
from graspgf_drake.score.checkpoint import load_state, read_checkpoint, save_checkpoint
from graspgf_drake.score.pointnet2 import build_groups
from graspgf_drake.score.score_net import ARCHS, ScoreNet, ScoreNetConfig, arch_config
from graspgf_drake.score.sde import dsm_loss

CHECKPOINT_NAME = "last.pt"


@dataclass
class TrainConfig:
    out: Path
    epochs: int = 100
    batch_size: int = 256
    lr: float = 2e-4
    ema: float = 0.999
    seed: int = 0
    device: str = "auto"
    grad_clip: float = 1.0
    max_minutes: float | None = None
    max_steps: int | None = None
    checkpoint_every: int = 500
    val_every: int = 1          # epochs between validation losses (small data sets: many tiny epochs)
    resume: bool = True
    progress: bool = True
    model: ScoreNetConfig = field(default_factory=ScoreNetConfig)


@dataclass
class TrainResult:
    model: ScoreNet
    ema_model: ScoreNet
    step: int
    epoch: int
    train_losses: list[float]
    val_losses: list[float]
    checkpoint: Path
    samples_per_s: float


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name not in ("cpu", "cuda"):
        raise ValueError(f"--device must be auto, cpu or cuda, got {name!r}")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: no CUDA device is available")
    return torch.device(name)


class _Tensors:
    """A data set as tensors on the training device, with each object's cloud grouping precomputed."""

    def __init__(self, ds: gds.GraspDataset, model_cfg: ScoreNetConfig, device: torch.device):
        if len(ds) == 0:
            raise ValueError("training data set has no grasps")
        f = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32, device=device)  # noqa: E731
        self.joints = f(ds.joints_normalised)
        self.pos = f(ds.wrist_pos)
        self.quat = f(ds.wrist_quat)
        self.obj = torch.as_tensor(ds.object_index, dtype=torch.long, device=device)
        self.clouds = f(ds.clouds)
        self.groups = build_groups(self.clouds, model_cfg.pointnet)

    def __len__(self) -> int:
        return len(self.joints)

    def loss(self, model: ScoreNet, idx: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
        o = self.obj[idx]
        cond = model.encode(self.clouds[o], self.pos[idx], self.quat[idx], self.groups.index(o))
        return dsm_loss(lambda x, t: model(x, t, cond), model.embed(self.joints[idx]), model.sde, gen)


def subset_objects(ds: gds.GraspDataset, objects: np.ndarray) -> gds.GraspDataset:
    """The grasps of the objects with indices ``objects`` (object arrays re-indexed)."""
    objects = np.asarray(sorted(set(int(k) for k in objects)), dtype=np.int64)
    remap = np.full(len(ds.object_names), -1, dtype=np.int64)
    remap[objects] = np.arange(len(objects))
    keep = np.flatnonzero(remap[ds.object_index] >= 0)
    return gds.GraspDataset(ds.joints[keep], ds.wrist_pos[keep], ds.wrist_quat[keep], remap[ds.object_index[keep]],
                            ds.object_names[objects], ds.object_pose[objects], ds.clouds[objects])


def split_by_object(ds: gds.GraspDataset, fraction: float, seed: int = 0) -> tuple[gds.GraspDataset, gds.GraspDataset]:
    """(train, val): ``fraction`` of the objects that have grasps (at least one object when two or
    more have grasps, and never all of them) go to val with all their grasps; seeded."""
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"val fraction must be in [0, 1), got {fraction}")
    used = np.unique(ds.object_index)
    n_val = int(round(fraction * len(used)))
    if fraction > 0 and len(used) >= 2:
        n_val = min(max(n_val, 1), len(used) - 1)
    else:
        n_val = 0
    perm = np.random.default_rng(seed).permutation(used)
    return subset_objects(ds, perm[n_val:]), subset_objects(ds, perm[:n_val])


def _rng_state() -> dict:
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {"torch": torch.get_rng_state(), "numpy": [name, keys.tolist(), pos, has_gauss, cached],
            "python": random.getstate(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else []}


def _set_rng_state(s: dict) -> None:
    torch.set_rng_state(s["torch"])
    name, keys, pos, has_gauss, cached = s["numpy"]
    np.random.set_state((name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached))
    py = s["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    if s["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(s["cuda"])


def _epoch_order(n: int, seed: int, epoch: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed * 1_000_003 + epoch)
    return torch.randperm(n, generator=g)


@torch.no_grad()
def _ema_update(ema: ScoreNet, model: ScoreNet, decay: float) -> None:
    for pe, pm in zip(ema.parameters(), model.parameters()):
        pe.mul_(decay).add_(pm, alpha=1.0 - decay)


@torch.no_grad()
def evaluate(model: ScoreNet, data: _Tensors, seed: int, batch_size: int = 512) -> float:
    """DSM loss with a fixed noise seed (so successive evaluations are comparable)."""
    gen = torch.Generator().manual_seed(seed + 7919)
    total, n = 0.0, len(data)
    for s in range(0, n, batch_size):
        idx = torch.arange(s, min(n, s + batch_size), device=data.joints.device)
        total += float(data.loss(model, idx, gen)) * len(idx)
    return total / n


def save_loss_plot(train_losses: list[float], val_losses: list[float], steps_per_epoch: int, path: Path,
                   val_every: int = 1) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    if train_losses:
        y = np.asarray(train_losses)
        ax.plot(y, alpha=0.3, lw=0.5, label="train (per step)")
        w = max(1, min(len(y) // 20, 200))
        if w > 1:
            ax.plot(np.arange(w - 1, len(y)), np.convolve(y, np.ones(w) / w, "valid"), label=f"train ({w}-step mean)")
    if val_losses:
        ax.plot(np.arange(1, len(val_losses) + 1) * steps_per_epoch * val_every, val_losses, "o-", label="val (EMA)")
    ax.set_xlabel("step")
    ax.set_ylabel("DSM loss  E||std s + z||^2")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)


def train(cfg: TrainConfig, data: gds.GraspDataset, val: gds.GraspDataset | None = None) -> TrainResult:
    """Train (or resume training in ``cfg.out``) and return the final model, EMA model and losses."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    device = pick_device(cfg.device)
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed % 2**32)
    random.seed(cfg.seed)

    model = ScoreNet(cfg.model).to(device)
    ema = copy.deepcopy(model).eval()
    for p in ema.parameters():
        p.requires_grad_(False)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    gen = torch.Generator().manual_seed(cfg.seed)
    step = epoch = in_epoch = 0
    train_losses: list[float] = []
    val_losses: list[float] = []

    ckpt_path = out / CHECKPOINT_NAME
    if cfg.resume and ckpt_path.exists():
        ck = read_checkpoint(ckpt_path, device)
        if ScoreNetConfig.from_dict(ck["config"]) != cfg.model:
            raise ValueError(f"{ckpt_path}: checkpoint was trained with another model config; use a new --out")
        load_state(model, ck["model"], f"{ckpt_path} (model)")
        load_state(ema, ck["ema"], f"{ckpt_path} (ema)")
        opt.load_state_dict(ck["optimizer"])
        gen.set_state(ck["generator"])
        _set_rng_state(ck["rng"])
        step, epoch, in_epoch = ck["step"], ck["epoch"], ck["in_epoch"]
        train_losses, val_losses = list(ck["train_losses"]), list(ck["val_losses"])

    tr = _Tensors(data, cfg.model, device)
    va = _Tensors(val, cfg.model, device) if val is not None and len(val) else None
    steps_per_epoch = math.ceil(len(tr) / cfg.batch_size)

    def checkpoint(path: Path = ckpt_path) -> None:
        save_checkpoint({"config": cfg.model.to_dict(), "model": model.state_dict(), "ema": ema.state_dict(),
                         "optimizer": opt.state_dict(), "generator": gen.get_state(), "rng": _rng_state(),
                         "step": step, "epoch": epoch, "in_epoch": in_epoch, "train_losses": train_losses,
                         "val_losses": val_losses,
                         "train_config": {k: str(v) for k, v in asdict(cfg).items() if k != "model"}}, path)
        save_loss_plot(train_losses, val_losses, steps_per_epoch, out / "loss.png", cfg.val_every)

    t_start = time.monotonic()
    steps_run = 0
    total = cfg.epochs * steps_per_epoch
    if cfg.max_steps is not None:
        total = min(total, cfg.max_steps)
    bar = tqdm(total=total, initial=min(step, total), disable=not cfg.progress, desc="score DSM", unit="step")
    stop = False
    model.train()
    while epoch < cfg.epochs and not stop:
        order = _epoch_order(len(tr), cfg.seed, epoch).to(device)
        while in_epoch < steps_per_epoch:
            if cfg.max_steps is not None and step >= cfg.max_steps:
                stop = True
                break
            if cfg.max_minutes is not None and time.monotonic() - t_start > 60.0 * cfg.max_minutes:
                stop = True
                break
            idx = order[in_epoch * cfg.batch_size:(in_epoch + 1) * cfg.batch_size]
            loss = tr.loss(model, idx, gen)
            if not torch.isfinite(loss):
                raise FloatingPointError(f"DSM loss became {float(loss)} at step {step}")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            _ema_update(ema, model, cfg.ema)
            step += 1
            in_epoch += 1
            steps_run += 1
            train_losses.append(float(loss.detach()))
            bar.update(1)
            if steps_run % 10 == 1 or steps_run < 10:
                rate = steps_run * cfg.batch_size / max(time.monotonic() - t_start, 1e-9)
                bar.set_postfix(loss=f"{train_losses[-1]:.3f}", epoch=epoch, samples_s=f"{rate:.0f}")
            if cfg.checkpoint_every and step % cfg.checkpoint_every == 0:
                checkpoint()
        if in_epoch >= steps_per_epoch:
            epoch += 1
            in_epoch = 0
            if va is not None and epoch % max(cfg.val_every, 1) == 0:
                val_losses.append(evaluate(ema, va, cfg.seed))
                if val_losses[-1] <= min(val_losses):
                    checkpoint(out / "best.pt")  # lowest validation loss so far (small data sets overfit)
                if cfg.progress:
                    bar.write(f"epoch {epoch}: val DSM loss (EMA) {val_losses[-1]:.4f}")
    bar.close()
    checkpoint()
    elapsed = time.monotonic() - t_start
    sps = steps_run * cfg.batch_size / elapsed if steps_run else 0.0
    return TrainResult(model.eval(), ema, step, epoch, train_losses, val_losses, ckpt_path, sps)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m graspgf_drake.score.train", description=__doc__.split("\n\n")[0])
    p.add_argument("--data", required=True, type=Path, help="training grasp data set (.npz, grasps.dataset format)")
    p.add_argument("--val", type=Path, help="validation data set; its EMA DSM loss is logged per epoch")
    p.add_argument("--val-fraction", type=float, default=0.1,
                   help="without --val: hold out this fraction of --data's OBJECTS (all their grasps) for "
                        "validation (default 0.1; 0 = no validation)")
    p.add_argument("--arch", default="small", choices=sorted(ARCHS),
                   help="score network: 'small' (the default primitive's, ~1 ms a^p), 'wide' (small's encoder, the "
                        "released trunk widths), 'fine' (small, twice the SA centres) or 'released' (the authors' network)")
    p.add_argument("--out", required=True, type=Path, help="output folder (last.pt, loss.png); resumed if present")
    p.add_argument("--epochs", type=int, default=100)
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--lr", type=float, default=None,
                   help="Adam learning rate (default 2e-4; when resuming, the checkpoint's; another one is refused)")
    p.add_argument("--ema", type=float, default=0.999)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"))
    p.add_argument("--max-minutes", type=float, help="stop (with a checkpoint) after this wall time")
    p.add_argument("--max-steps", type=int, help="stop (with a checkpoint) at this total step count")
    p.add_argument("--checkpoint-every", type=int, default=500, help="steps between checkpoints")
    p.add_argument("--val-every", type=int, default=1, help="epochs between validation losses")
    p.add_argument("--joint-encoding", default=None, choices=("raw", "sincos", "sincos36"),
                   help="override the architecture's joint encoding (small: raw, released: sincos36)")
    p.add_argument("--no-resume", action="store_true", help="start afresh even if OUT/last.pt exists")
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch default)")
    p.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    return p


def _write_split(path: Path, data: gds.GraspDataset, val: gds.GraspDataset, a: argparse.Namespace) -> None:
    import json

    from graspgf_drake.atomic_file import atomic_write_text
    info = {"data": str(a.data), "val": str(a.val) if a.val else None, "val_fraction": a.val_fraction, "seed": a.seed,
            "train_objects": data.object_names.tolist(), "val_objects": val.object_names.tolist(),
            "train_grasps": len(data), "val_grasps": len(val)}
    atomic_write_text(path, json.dumps(info, indent=1))


def main(argv: list[str] | None = None) -> TrainResult:
    import sys

    ap = _parser()
    ap.error = lambda message: ap.exit(2, f"{ap.prog}: error: {message} (see --help)\n")  # one line
    a = ap.parse_args(argv)
    if not 0.0 <= a.ema < 1.0:
        ap.error(f"--ema {a.ema}: the EMA decay must be in [0, 1)")
    if a.batch_size < 1:
        ap.error(f"--batch-size {a.batch_size}: must be >= 1")
    if a.lr is not None and not (math.isfinite(a.lr) and a.lr > 0):
        ap.error(f"--lr {a.lr}: must be a positive number")
    for name, low in (("epochs", 1), ("max_steps", 1), ("checkpoint_every", 0), ("val_every", 1), ("threads", 0)):
        v = getattr(a, name)
        if v is not None and v < low:
            ap.error(f"--{name.replace('_', '-')} {v}: must be >= {low}")
    if a.max_minutes is not None and not (math.isfinite(a.max_minutes) and a.max_minutes > 0):
        ap.error(f"--max-minutes {a.max_minutes}: must be a positive number")
    if not (math.isfinite(a.val_fraction) and 0.0 <= a.val_fraction < 1.0):
        ap.error(f"--val-fraction {a.val_fraction}: must be in [0, 1)")
    try:
        lr = a.lr if a.lr is not None else 2e-4
        ckpt_path = a.out / CHECKPOINT_NAME
        if not a.no_resume and ckpt_path.exists():
            # The optimiser state restores the checkpoint's learning rate: another --lr would be
            # silently ignored, so it is refused; without --lr the checkpoint's is used.
            old = read_checkpoint(ckpt_path).get("train_config", {}).get("lr")
            if old is not None:
                if a.lr is not None and not math.isclose(float(old), a.lr, rel_tol=1e-9):
                    ap.error(f"--lr {a.lr}: {ckpt_path} was trained with lr {float(old):g}; resuming keeps it "
                             "(omit --lr), or start afresh with --no-resume or another --out")
                lr = float(old)
                print(f"resuming {ckpt_path} with its lr {lr:g}", file=sys.stderr)
        if a.threads:
            torch.set_num_threads(a.threads)
        data = gds.load(a.data)
        val = gds.load(a.val) if a.val else None
        if val is None and a.val_fraction > 0:
            data, val = split_by_object(data, a.val_fraction, a.seed)
            print(f"validation: {len(val.object_names)} of {len(val.object_names) + len(data.object_names)} objects "
                  f"({len(val)} grasps) held out of {a.data} by object (--val-fraction {a.val_fraction:g})",
                  file=sys.stderr)
        model_cfg = arch_config(a.arch)
        if a.joint_encoding is not None:
            model_cfg = dataclasses.replace(model_cfg, joint_encoding=a.joint_encoding)
    except (ValueError, OSError) as e:
        if a.debug:
            raise
        print(f"{ap.prog}: error: {e}", file=sys.stderr)
        raise SystemExit(1) from None
    cfg = TrainConfig(out=a.out, epochs=a.epochs, batch_size=a.batch_size, lr=lr, ema=a.ema, seed=a.seed,
                      device=a.device, max_minutes=a.max_minutes, max_steps=a.max_steps,
                      checkpoint_every=a.checkpoint_every, val_every=a.val_every, resume=not a.no_resume,
                      model=model_cfg)
    a.out.mkdir(parents=True, exist_ok=True)
    if val is not None:
        _write_split(a.out / "split.json", data, val, a)
    res = train(cfg, data, val)
    print(f"step {res.step}, epoch {res.epoch}, last train loss {res.train_losses[-1] if res.train_losses else float('nan'):.4f}"
          f", {res.samples_per_s:.0f} samples/s, checkpoint {res.checkpoint}")
    return res


if __name__ == "__main__":
    main()
