"""The action rule of the residual policy: network output (+ a^p) -> the task's action in (-1, 1).

The task then moves the joint targets by ``action * action_scale`` (0.05 rad,
:func:`graspgf_drake.task.action.apply_action`)."""

from __future__ import annotations

import numpy as np

from graspgf_drake.residual.config import N_ACT


def compose_action(out: np.ndarray, primitive: np.ndarray | None, mode: str = "full") -> np.ndarray:
    """(B, out_dim) or (out_dim,) network output and a^p (B, 18) -> clipped action (B, 18) / (18,).

    full: a^p * out[:18] + out[18:]; no_scale: a^p + out; no_residual: a^p * out; ppo, ppo_goal, ilad: out."""
    out = np.asarray(out, dtype=float)
    if mode in ("ppo", "ppo_goal", "ilad"):
        a = out
    else:
        ap = np.asarray(primitive, dtype=float)
        if mode == "full":
            a = ap * out[..., :N_ACT] + out[..., N_ACT:]
        elif mode == "no_scale":
            a = ap + out
        elif mode == "no_residual":
            a = ap * out
        else:
            raise ValueError(f"unknown mode {mode!r}")
    return np.clip(a, -1.0, 1.0)
