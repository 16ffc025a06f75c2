"""What defines one episode and what comes out of it (plain arrays; the Diagram that runs it is
:class:`systems.episode.GraspEpisode`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from graspgf_drake import hand_description as hd
from graspgf_drake.objects.asset import CLOUD_POINTS


@dataclass
class EpisodeSpec:
    """Everything that defines one episode (all in the world frame W)."""

    object_pose: np.ndarray                 # (7,)
    trajectory: np.ndarray                  # (T+1, 7) wrist poses at the policy ticks
    cloud: np.ndarray                       # (CLOUD_POINTS, 3) object cloud in W
    initial_joints: np.ndarray = field(default_factory=hd.open_hand)
    goal_joints: np.ndarray | None = None   # J* of the grasp this trajectory ends at

    def validate(self) -> "EpisodeSpec":
        for name, arr, shape in (("object_pose", self.object_pose, (7,)), ("cloud", self.cloud, (CLOUD_POINTS, 3)),
                                 ("initial_joints", self.initial_joints, (len(hd.ACTUATED_JOINTS),))):
            a = np.asarray(arr)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ValueError(f"EpisodeSpec.{name} must be finite with shape {shape}, got {a.shape}")
        tr = np.asarray(self.trajectory)
        if tr.ndim != 2 or tr.shape[1] != 7 or len(tr) < 2 or not np.all(np.isfinite(tr)):
            raise ValueError(f"EpisodeSpec.trajectory must be finite (K>=2, 7), got {tr.shape}")
        return self


@dataclass
class EpisodeResult:
    success: bool
    lift_height: float           # object rise during the lift (m), clamped to [0, lift height]
    distance_change: float       # object-wrist distance after minus before the rise (m)
    translation_cm: float        # object translation during the grasping phase
    rotation: float              # 1 - cos(angle between initial and final object x axis)
    posture: float               # ||J_final - J*|| (rad), NaN without a goal
    final_joints: np.ndarray

    def summary(self) -> dict:
        d = asdict(self)
        d.pop("final_joints")
        return d
