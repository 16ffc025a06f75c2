"""The finger policies by name, for the entry points (simulate, evaluate, deploy).

``scripted``: straight-line close to J* over the last ``close_steps`` ticks (privileged);
``primitive``: a^p every tick (the paper's "w/o RL"); ``primitive_timed``: a^p over the last
``close_steps`` ticks only (GraspGF's "how" with a fixed "when"); ``residual``: the trained
residual policy on a^p (GraspGF's full method, ``residual_checkpoint``, default
checkpoints/residual/policy.pt); ``ppo`` / ``ppo_goal``: the learned baselines
(checkpoints/residual/<name>.pt unless ``residual_checkpoint`` is given).
"""

from __future__ import annotations

from pathlib import Path

from graspgf_drake.task.config import TaskConfig
from graspgf_drake.task.scripted import CloseToJoints

POLICIES = ("scripted", "primitive", "primitive_timed", "residual", "ppo", "ppo_goal")
LEARNED = ("residual", "ppo", "ppo_goal")


def learned_checkpoint(kind: str) -> Path:
    """The default checkpoint of a learned policy: checkpoints/residual/policy.pt for ``residual``,
    checkpoints/residual/<kind>.pt for the baselines."""
    from systems.residual_policy import DEFAULT_RESIDUAL
    return DEFAULT_RESIDUAL if kind == "residual" else DEFAULT_RESIDUAL.with_name(f"{kind}.pt")


def make_policy(kind: str, checkpoint: Path | None, close_steps: int = 25, task: TaskConfig | None = None,
                residual_checkpoint: Path | None = None):
    """The policy called ``kind`` (see the module docstring) for the task ``task`` (default: the paper's)."""
    task = task or TaskConfig()
    horizon = task.horizon
    if kind == "scripted":
        return CloseToJoints(close_steps=close_steps, horizon=horizon, action_base=task.action_base,
                             action_scale=task.action_scale)
    if kind in ("primitive", "primitive_timed"):
        from systems.graspgf_primitive import GraspGFPrimitivePolicy
        start = horizon - close_steps if kind == "primitive_timed" else 0
        return GraspGFPrimitivePolicy.from_checkpoint(checkpoint, start_step=start)
    if kind in LEARNED:
        from systems.residual_policy import ResidualPolicy
        path = residual_checkpoint or learned_checkpoint(kind)
        if not Path(path).exists():
            raise FileNotFoundError(f"policy {kind!r}: no checkpoint {path} (python -m graspgf_drake.residual.train)")
        return ResidualPolicy.from_checkpoint(path, checkpoint)  # default: the primitive it was trained on
    raise ValueError(f"unknown policy {kind!r}; expected one of {POLICIES}")
