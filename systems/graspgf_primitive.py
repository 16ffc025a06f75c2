"""The GraspGF primitive used directly as the finger policy ("Ours w/o RL").

``GraspGFPrimitivePolicy`` carries the score network's primitive a^p = s(J | o, b, t = 0.005),
denormalised to joint space and normalised by its max-abs
(:func:`graspgf_drake.score.primitive.score_to_action`). In a Diagram,
:func:`systems.policy_system.add_policy` sees its ``primitive`` and adds a
:class:`~systems.policy_system.GraspGFPrimitive` system whose ``primitive_action`` port feeds the
policy (evaluated once per policy tick); outside a Diagram it computes a^p itself.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from graspgf_drake.score.checkpoint import load_score_model
from graspgf_drake.score.primitive import PRIMITIVE_T, PrimitivePolicy
from graspgf_drake import hand_description as hd
from graspgf_drake.task.observation import Observation

THUMB = np.array([j.startswith("rh_TH") for j in hd.ACTUATED_JOINTS])  # the thumb's five actuated joints


class GraspGFPrimitivePolicy:
    """a^p as the action. ``start_step`` > 0 holds the fingers until that tick: a fixed "when" in
    place of the residual policy's learned one (an ablation; the paper's "w/o RL" is start_step=0).
    ``near_distance`` (m) holds them instead while the wrist is farther than that from the object's
    nearest cloud point (the observation's own cloud and wrist pose): a "when" by distance, not time.
    ``thumb_start_step`` (>= ``start_step``) holds the thumb's joints longer, until that tick: a per-joint "when"."""

    def __init__(self, model, t: float = PRIMITIVE_T, jit: bool = True, start_step: int = 0,
                 near_distance: float | None = None, thumb_start_step: int | None = None):
        if near_distance is not None and not (np.isfinite(near_distance) and near_distance > 0):
            raise ValueError(f"near_distance {near_distance!r}: must be a positive distance in metres")
        if thumb_start_step is not None and thumb_start_step < start_step:
            raise ValueError(f"thumb_start_step {thumb_start_step} is before start_step {start_step}")
        self.thumb_start_step = thumb_start_step
        self.model = model
        self.primitive = PrimitivePolicy(model, t=t, jit=jit)
        self.start_step = start_step
        self.near_distance = near_distance

    def holds(self, obs: Observation) -> bool:
        """True while the gate keeps the fingers still (before ``start_step``, or farther than ``near_distance``)."""
        if obs.step < self.start_step:
            return True
        if self.near_distance is None:
            return False
        return float(np.min(np.linalg.norm(np.asarray(obs.cloud) - obs.wrist_pose[:3], axis=1))) > self.near_distance

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "cpu", **kwargs) -> "GraspGFPrimitivePolicy":
        model, _ = load_score_model(path, device=device)
        return cls(model, **kwargs)

    def reset(self, info: dict) -> None:
        pass

    def primitive_action(self, obs: Observation) -> np.ndarray:
        """a^p (18,) in [-1, 1] for the observation (cloud and wrist pose in the world frame)."""
        a = self.primitive(obs.joints, obs.cloud, obs.wrist_pose[:3], obs.wrist_pose[3:])
        return np.asarray(a, dtype=float).reshape(-1)

    def __call__(self, obs: Observation) -> np.ndarray:
        if self.holds(obs):
            return np.zeros(len(obs.joints))
        if obs.primitive_action is not None:  # in a Diagram: from the GraspGFPrimitive system's port
            a = np.array(obs.primitive_action, dtype=float)
        else:
            a = np.array(self.primitive_action(obs), dtype=float)
        if self.thumb_start_step is not None and obs.step < self.thumb_start_step:
            a[THUMB] = 0.0
        return a

    def batch(self, joints: np.ndarray, clouds: np.ndarray, wrist_poses: np.ndarray) -> np.ndarray:
        """Batched a^p for vectorised rollouts: joints (B,18), clouds (B,N,3), wrist poses (B,7)."""
        a = self.primitive(joints, clouds, wrist_poses[:, :3], wrist_poses[:, 3:])
        return np.asarray(a, dtype=float)
