"""Score-network checkpoint files: atomic writes and validated reads.

A checkpoint is a ``torch.save`` dict with ``format == FORMAT`` and ``format_version ==
FORMAT_VERSION`` holding ``config`` (ScoreNetConfig.to_dict()), ``model`` and ``ema`` state dicts and,
for training checkpoints, the optimiser, RNG states, epoch/step counters and loss history (see
:mod:`graspgf_drake.score.train`). Only plain containers and tensors are stored, so files load with
``torch.load(weights_only=True)``. Writes go to a temporary file in the same folder, are fsynced and
renamed over the target, so a killed writer leaves the previous checkpoint intact.
"""

from __future__ import annotations

from pathlib import Path

import torch

from graspgf_drake.atomic_file import atomic_write
from graspgf_drake.score.score_net import ScoreNet, ScoreNetConfig

FORMAT = "graspgf-score-checkpoint"
FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint file that is missing, unreadable, of another format/version or of other shapes."""


def save_checkpoint(payload: dict, path: str | Path) -> Path:
    """Write ``payload`` (format keys added) atomically to ``path``."""
    path = Path(path)
    with atomic_write(path) as f:
        torch.save({**payload, "format": FORMAT, "format_version": FORMAT_VERSION}, f)
    return path


def read_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> dict:
    """Load and check the envelope of a checkpoint; errors name the file and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        ckpt = torch.load(path, map_location=device, weights_only=True)
    except Exception as e:  # noqa: BLE001 - any reader failure means "not a checkpoint"
        raise CheckpointError(f"{path}: not a readable torch checkpoint ({type(e).__name__}: {e})") from e
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a GraspGF score checkpoint (missing format tag '{FORMAT}')")
    if ckpt.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format_version is {ckpt.get('format_version')!r}, "
                              f"this code reads {FORMAT_VERSION}")
    if "config" not in ckpt:
        raise CheckpointError(f"{path}: checkpoint lacks 'config'")
    if "model" not in ckpt and "ema" not in ckpt:
        raise CheckpointError(f"{path}: checkpoint lacks 'model' and 'ema' weights")
    return ckpt


def load_state(model: torch.nn.Module, state: dict, what: str) -> None:
    """``load_state_dict`` with errors that list missing/unexpected keys and mismatching shapes."""
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    bad = [f"{k}: file {tuple(state[k].shape)} vs model {tuple(own[k].shape)}"
           for k in own if k in state and tuple(state[k].shape) != tuple(own[k].shape)]
    if missing or unexpected or bad:
        raise CheckpointError(f"{what}: state does not fit the model; missing {missing[:5]}, "
                              f"unexpected {unexpected[:5]}, shape mismatches {bad[:5]}")
    model.load_state_dict(state)


def load_score_model(path: str | Path, device: str | torch.device = "cpu",
                     use_ema: bool = True) -> tuple[ScoreNet, ScoreNetConfig]:
    """The trained ScoreNet (EMA weights unless ``use_ema=False``) in eval mode, and its config."""
    ckpt = read_checkpoint(path, device)
    try:
        cfg = ScoreNetConfig.from_dict(ckpt["config"])
    except Exception as e:  # noqa: BLE001
        raise CheckpointError(f"{path}: bad 'config' in checkpoint ({e})") from e
    model = ScoreNet(cfg).to(device)
    key = "ema" if use_ema and "ema" in ckpt else "model"
    if key not in ckpt:
        raise CheckpointError(f"{path}: checkpoint has no '{key}' weights")
    state = {k: v.float() if v.is_floating_point() else v for k, v in ckpt[key].items()}
    load_state(model, state, f"{path} ({key})")
    return model.eval(), cfg


def export_inference_checkpoint(src: str | Path, dst: str | Path, half: bool = True) -> Path:
    """A small deployable file from a training checkpoint: config + EMA weights only (fp16 by default).

    Training checkpoints also hold the raw weights, Adam moments and RNG states (about 4x larger);
    the demo and deployment need only the EMA weights. fp16 storage halves the size again and is
    loaded back as fp32 (measured on a trained model: max |a^p(fp16) - a^p(fp32)| = 4e-4 over
    50 random joint vectors and grasp conditions, with a^p in [-1, 1]).
    """
    ckpt = read_checkpoint(src)
    ema = ckpt.get("ema", ckpt.get("model"))
    if ema is None:
        raise CheckpointError(f"{src}: no weights to export")
    weights = {k: (v.half() if half and v.is_floating_point() else v).contiguous() for k, v in ema.items()}
    info = {k: ckpt[k] for k in ("step", "epoch", "train_info") if k in ckpt}
    return save_checkpoint({"config": ckpt["config"], "model": weights, "exported_from": str(src), **info}, dst)

