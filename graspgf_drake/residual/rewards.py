"""Reward terms as plain functions on arrays (batched over envs on the first axis)."""

from __future__ import annotations

import numpy as np

from graspgf_drake.residual.config import RewardConfig


def r_sim(primitive: np.ndarray, dq: np.ndarray, cfg: RewardConfig = RewardConfig(),
          action_scale: float = 0.05) -> np.ndarray:
    """lambda_a * <a^p / (|a^p| + eps), dJ> (/ (action_scale * 18) for the released code's scaling).

    ``primitive`` a^p (..., 18) of the tick, ``dq`` J_{t+1} - J_t in rad (..., 18)."""
    ap = np.asarray(primitive, dtype=float)
    dq = np.asarray(dq, dtype=float)
    if cfg.sim == "released":
        d = ap / (np.abs(ap) + cfg.eps)
        return cfg.lambda_a * np.sum(dq * d, axis=-1) / (action_scale * ap.shape[-1])
    return cfg.lambda_a * np.sum(dq * np.sign(ap), axis=-1)


def r_sim_due(tick: np.ndarray | int, every: int) -> np.ndarray:
    """Whether r_sim is paid after policy tick ``tick`` (1-based): every ``every``-th tick."""
    return np.asarray(tick) % every == 0


def r_terminal(success: np.ndarray, rise: np.ndarray, cfg: RewardConfig = RewardConfig()) -> np.ndarray:
    """Success -> ``cfg.success``; else ``cfg.height`` * max(rise, 0)."""
    success = np.asarray(success, dtype=bool)
    return np.where(success, cfg.success, cfg.height * np.maximum(np.asarray(rise, dtype=float), 0.0))


def fingertip_distance(tips: np.ndarray, object_points: np.ndarray) -> np.ndarray:
    """Mean over the fingertips of the distance to the nearest object point: tips (B, 5, 3), points (B, N, 3)."""
    d = np.linalg.norm(tips[:, :, None, :] - object_points[:, None, :, :], axis=-1)
    return d.min(axis=-1).mean(axis=-1)


def r_distance(tips: np.ndarray, object_points: np.ndarray, cfg: RewardConfig = RewardConfig()) -> np.ndarray:
    """PPO baseline's dense term: -cfg.distance * mean fingertip-to-object distance (m)."""
    return -cfg.distance * fingertip_distance(tips, object_points)


def r_goal(joints: np.ndarray, goal: np.ndarray, cfg: RewardConfig = RewardConfig()) -> np.ndarray:
    """PPO(Goal)'s dense term: -cfg.goal * mean |J - J*| (rad)."""
    return -cfg.goal * np.mean(np.abs(np.asarray(joints) - np.asarray(goal)), axis=-1)


def combine(dense: np.ndarray, terminal_mask: np.ndarray, success: np.ndarray, rise: np.ndarray,
            cfg: RewardConfig = RewardConfig()) -> np.ndarray:
    """A tick's reward: ``dense`` on every tick; at the end, success replaces everything with
    ``cfg.success``, otherwise ``cfg.height`` * rise is added."""
    dense = np.asarray(dense, dtype=float)
    term = np.asarray(terminal_mask, dtype=bool)
    success = np.asarray(success, dtype=bool) & term
    out = dense + np.where(term, cfg.height * np.maximum(np.asarray(rise, dtype=float), 0.0), 0.0)
    return np.where(success, cfg.success, out)
