"""Demonstrations for the ILAD baseline: the scripted demonstrator's actions and their file (the
behaviour-cloning term PPO learns with is :class:`graspgf_drake.residual.callbacks.DemoBC`).

The paper's ILAD (Wu et al. 2023) generates sub-optimal grasping trajectories from the example grasps
and learns from them by imitation and RL, with PPO's reward. Here the demonstrator is the scripted
closer (:class:`graspgf_drake.task.scripted.CloseToJoints`, 71-75 % success in docs/results.md: a
straight line to the target grasp's J* over the last ``close_steps`` ticks), its line drawn from the
measured joints rather than the PD targets, which the observation does not carry. It is recorded in
the PPO baseline's own observation (no a^p, no J*: the demonstrator is privileged, the learner is
not). Learning follows DAPG, which ILAD builds on: behaviour cloning first
(``python -m graspgf_drake.residual.warm_start --ilad``), then PPO whose every update is followed by
behaviour-cloning steps on the demonstrations weighted by ``weight * decay ** k`` at update k
(``python -m graspgf_drake.residual.train --baseline ilad --demos ...``). Two simplifications, said
here: the cloning term is a mean-squared error of the policy's mean (the warm start's loss, which
leaves the exploration std alone) instead of DAPG's advantage-weighted log-likelihood, and it takes
its own optimizer steps after PPO's instead of joining PPO's gradient.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from graspgf_drake import hand_description as hd

DEMOS_FORMAT = 1


def scripted_output(ticks: np.ndarray, joints: np.ndarray, goal: np.ndarray, horizon: int, close_steps: int,
                    action_scale: float) -> np.ndarray:
    """(B, 18) the demonstrator's action for each env: 0 before the last ``close_steps`` ticks, then the
    step from the measured ``joints`` to the next point of their straight line to ``goal`` (J*, rad), in
    actions (clipped to (-1, 1)): ``CloseToJoints`` (action base ``measured``) with the line drawn from
    the joints instead of the PD targets (the same where the targets are at the fingers)."""
    ticks = np.asarray(ticks)
    joints = np.asarray(joints, dtype=float)
    goal = np.clip(np.asarray(goal, dtype=float), hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
    remaining = horizon - ticks
    active = (remaining <= close_steps) & (remaining > 0)
    step = (goal - joints) / np.maximum(remaining, 1)[:, None] / action_scale
    return np.where(active[:, None], np.clip(step, -1.0, 1.0), 0.0)


def save_demos(path: Path, obs: np.ndarray, action: np.ndarray, episode: np.ndarray, tick: np.ndarray,
               success: list[bool], config) -> Path:
    """Write the demonstrations (states in the learner's observation, the demonstrator's actions) with the
    config whose observation they are in; atomically (a temporary file renamed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, format_version=DEMOS_FORMAT, obs=np.asarray(obs, np.float32),
                        action=np.asarray(action, np.float32), episode=np.asarray(episode, np.int64),
                        tick=np.asarray(tick, np.int64), success=np.asarray(success, bool),
                        config=json.dumps(config.to_dict()))
    tmp.replace(path)
    return path


def load_demos(path: Path, config) -> tuple[np.ndarray, np.ndarray]:
    """(obs (N, obs_dim), action (N, 18)) of a demonstrations file, checked against ``config`` (the
    learner's): a missing or damaged file, another observation, NaN or an action outside (-1, 1) is a
    ``ValueError`` that names the file and the problem."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"demonstrations {path}: no such file (python -m graspgf_drake.residual.warm_start --ilad)")
    try:
        with np.load(path, allow_pickle=False) as d:
            version = int(d["format_version"])
            obs, action = d["obs"], d["action"]
            saved = json.loads(str(d["config"]))
    except Exception as e:  # noqa: BLE001 - any unreadable file: one message naming it
        raise ValueError(f"demonstrations {path}: cannot be read ({type(e).__name__}: {e})") from e
    if version != DEMOS_FORMAT:
        raise ValueError(f"demonstrations {path}: format {version}, this code reads {DEMOS_FORMAT}")
    if saved.get("mode") != config.mode or obs.ndim != 2 or obs.shape[1] != config.obs_dim:
        raise ValueError(f"demonstrations {path}: states of a {saved.get('mode')!r} policy with "
                         f"{obs.shape[1] if obs.ndim == 2 else obs.shape} entries; this run's {config.mode!r} policy reads {config.obs_dim}")
    if action.shape != (len(obs), config.out_dim) or not len(obs):
        raise ValueError(f"demonstrations {path}: actions {action.shape} for {len(obs)} states, "
                         f"expected ({len(obs)}, {config.out_dim}) and at least one")
    if not (np.isfinite(obs).all() and np.isfinite(action).all()):
        raise ValueError(f"demonstrations {path}: NaN or infinite values")
    if np.abs(action).max() > 1.0:
        raise ValueError(f"demonstrations {path}: actions outside (-1, 1) (max |a| {np.abs(action).max():.3f})")
    return obs.astype(np.float32), action.astype(np.float32)
