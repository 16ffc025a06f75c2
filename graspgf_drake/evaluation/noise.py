"""Observation noise on the policy's observed wrist pose (paper, appendix "Robustness to Perception
Noise"): Gaussian with the given standard deviation, added to the position (per axis, cm) and the
orientation (a rotation vector, per axis, degrees) separately, each clipped to +- its standard
deviation ("any noise exceeding these bounds will be clipped").

The noise is a function of (episode entropy, tick): the primitive system and the policy system see
the same perturbed pose at a tick, and a wrist-history entry keeps the noise of the tick it was
observed at. Only the observation changes; the wrist itself follows the true trajectory.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from graspgf_drake.task.observation import HISTORY, Observation
from graspgf_drake.trajectories import quaternion as quat


class WristNoise:
    """``Observation -> Observation`` with noisy ``wrist_pose`` and ``wrist_history``."""

    def __init__(self, deg: float, cm: float, horizon: int = 50):
        if deg < 0 or cm < 0:
            raise ValueError(f"noise levels must be >= 0, got {deg} deg, {cm} cm")
        self.deg, self.cm, self.horizon = float(deg), float(cm), int(horizon)
        self.reseed(0)

    def reseed(self, entropy) -> None:
        """Draw the episode's noise table (one row per tick, history ticks before 0 included)."""
        rng = np.random.default_rng(entropy)
        n = self.horizon + HISTORY + 2
        s_p, s_r = self.cm / 100.0, np.deg2rad(self.deg)
        self._dp = np.clip(rng.normal(0.0, 1.0, (n, 3)) * s_p, -s_p, s_p)
        self._dr = np.clip(rng.normal(0.0, 1.0, (n, 3)) * s_r, -s_r, s_r)

    def perturb(self, pose: np.ndarray, tick: int) -> np.ndarray:
        k = int(np.clip(tick + HISTORY, 0, len(self._dp) - 1))
        out = np.array(pose, dtype=float)
        out[:3] += self._dp[k]
        rv = self._dr[k]
        angle = float(np.linalg.norm(rv))
        if angle > 0:
            dq = quat.from_axis_angle(rv / angle, angle)
            q = quat.multiply(dq, out[3:])
            out[3:] = q / np.linalg.norm(q)
        return out

    def __call__(self, obs: Observation) -> Observation:
        if self.deg == 0 and self.cm == 0:
            return obs
        t = obs.step
        hist = np.array([self.perturb(p, t - (HISTORY - 1) + j) for j, p in enumerate(obs.wrist_history)])
        return dataclasses.replace(obs, wrist_pose=self.perturb(obs.wrist_pose, t), wrist_history=hist)


class WithObservationFilter:
    """A finger policy whose observations pass through ``observation_filter`` first (the policy and
    primitive systems apply it, see :func:`systems.policy_system.add_policy`); everything else is
    the wrapped policy's."""

    def __init__(self, policy, observation_filter):
        self.policy = policy
        self.observation_filter = observation_filter

    def reset(self, info: dict) -> None:
        self.policy.reset(info)

    def __call__(self, obs: Observation) -> np.ndarray:
        return self.policy(obs)

    def __getattr__(self, name):  # primitive, batch, ...: the wrapped policy's
        if name == "policy":
            raise AttributeError(name)
        return getattr(self.policy, name)
