"""The finger policies by name, for the entry points (simulate, evaluate, deploy).

``scripted``: straight-line close to J* over the last ``close_steps`` ticks (privileged);
``primitive``: a^p every tick (the paper's "w/o RL"); ``primitive_timed``: a^p over the last
``close_steps`` ticks only (GraspGF's "how" with a fixed "when"); ``primitive_near``: a^p while the
wrist is within ``near_distance`` of the object's cloud (a "when" by distance); ``residual``: the trained
residual policy on a^p (GraspGF's full method); ``residual_timed``: the same actor with
``primitive_timed``'s "when" (its action 0 before the last ``close_steps`` ticks; ours); ``ppo`` /
``ppo_goal`` / ``ilad``: the learned baselines (``ilad``: PPO with behaviour cloning of the scripted
closer's demonstrations) and ``no_scale`` / ``no_residual``: the ablations w/o a^s and w/o a^r. Each learned one runs
``residual_checkpoint`` if given, else its committed file (``model_paths.LEARNED_CHECKPOINTS``). A
learned checkpoint holds its mode (ResidualConfig.mode); loading it under another policy's name is
refused, so a table row always says what it ran.
"""

from __future__ import annotations

from pathlib import Path

from graspgf_drake.task.config import TaskConfig
from graspgf_drake.task.scripted import CloseToJoints

LEARNED = ("residual", "residual_timed", "ppo", "ppo_goal", "ilad", "no_scale", "no_residual")
POLICIES = ("scripted", "primitive", "primitive_timed", "primitive_near") + LEARNED
# m: primitive_near's default, the best of 0.10-0.22 m on 80 training episodes (docs/results/category_coverage/PLAN.md, N)
NEAR_DISTANCE = 0.18


def learned_mode(kind: str) -> str:
    """The ResidualConfig.mode a learned policy's checkpoint must hold (``residual``: GraspGF's full method)."""
    return "full" if kind in ("residual", "residual_timed") else kind


def learned_checkpoint(kind: str) -> Path:
    """The committed checkpoint a learned policy runs by default
    (:data:`graspgf_drake.model_paths.LEARNED_CHECKPOINTS`)."""
    from graspgf_drake.model_paths import LEARNED_CHECKPOINTS
    return LEARNED_CHECKPOINTS[kind]


def make_policy(kind: str, checkpoint: Path | None, close_steps: int = 25, task: TaskConfig | None = None,
                residual_checkpoint: Path | None = None, near_distance: float | None = None,
                thumb_close_steps: int | None = None):
    """The policy called ``kind`` (see the module docstring) for the task ``task`` (default: the paper's).
    ``checkpoint``: the primitive's score network (None: the committed one; for a learned policy, the
    primitive.pt beside its checkpoint). ``near_distance``: ``primitive_near``'s distance (m; None: NEAR_DISTANCE).
    ``thumb_close_steps``: ``primitive_timed``'s thumb acts over the last K ticks only (None: as the other joints)."""
    task = task or TaskConfig()
    horizon = task.horizon
    if kind == "scripted":
        return CloseToJoints(close_steps=close_steps, horizon=horizon, action_base=task.action_base,
                             action_scale=task.action_scale)
    if kind in ("primitive", "primitive_timed", "primitive_near"):  # one policy, three gates
        from systems.graspgf_primitive import GraspGFPrimitivePolicy
        from graspgf_drake.model_paths import PRIMITIVE_CHECKPOINT
        timed = kind == "primitive_timed"
        near = (NEAR_DISTANCE if near_distance is None else near_distance) if kind == "primitive_near" else None
        return GraspGFPrimitivePolicy.from_checkpoint(
            checkpoint or PRIMITIVE_CHECKPOINT, start_step=horizon - close_steps if timed else 0,
            thumb_start_step=horizon - thumb_close_steps if timed and thumb_close_steps is not None else None,
            near_distance=near)
    if kind in LEARNED:
        from systems.residual_policy import ResidualPolicy
        path = residual_checkpoint or learned_checkpoint(kind)
        if not Path(path).exists():
            raise FileNotFoundError(f"policy {kind!r}: no checkpoint {path} (python -m graspgf_drake.residual.train)")
        start = horizon - close_steps if kind == "residual_timed" else None  # None: the checkpoint's own
        policy = ResidualPolicy.from_checkpoint(path, checkpoint, start_step=start)  # default: its primitive
        if policy.config.mode != learned_mode(kind):
            raise ValueError(f"policy {kind!r}: {path} holds a {policy.config.mode!r} policy, not "
                             f"{learned_mode(kind)!r}; run it as --policy "
                             f"{'residual' if policy.config.mode == 'full' else policy.config.mode}")
        return policy
    raise ValueError(f"unknown policy {kind!r}; expected one of {POLICIES}")
