"""What a finger policy sees each tick: built by one function (:func:`make_observation`) in the task
Diagram's policy system, the gym env and the deployment, and turned into the gym's normalised dict
by :func:`to_gym_observation`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gymnasium import spaces

from graspgf_drake import hand_description as hd
from graspgf_drake.objects.asset import CLOUD_POINTS

N_FINGER = len(hd.FINGER_JOINTS)
_ACT_IDX = np.array([hd.FINGER_JOINTS.index(n) for n in hd.ACTUATED_JOINTS])
_UND_IDX = np.array([hd.FINGER_JOINTS.index(n) for n in hd.UNDERACTUATED_JOINTS])
HISTORY = 5


@dataclass
class Observation:
    """One tick's observation (paper: J, J^u, o, H_t), radians and world frame."""

    joints: np.ndarray            # (18,) actuated joint positions, rad
    underactuated: np.ndarray     # (4,) J1 positions, rad
    targets: np.ndarray           # (18,) current PD targets, rad
    wrist_pose: np.ndarray        # (7,) current wrist pose in W
    wrist_history: np.ndarray     # (5, 7) last 5 tick poses, oldest first
    cloud: np.ndarray             # (1024, 3) object cloud in W, captured at the episode start
    step: int                     # policy tick index, 0..T
    primitive_action: np.ndarray | None = None  # (18,) a^p, where the Diagram computes it

    @property
    def joints_normalised(self) -> np.ndarray:
        return hd.normalise_joints(self.joints)

    @property
    def underactuated_normalised(self) -> np.ndarray:
        return hd.normalise_underactuated(self.underactuated)


def observation_space() -> spaces.Dict:
    """The gym observation: normalised joints, wrist history, the object cloud in W, progress."""
    return spaces.Dict({
        "joints": spaces.Box(-1.0, 1.0, (len(hd.ACTUATED_JOINTS),), np.float32),
        "underactuated": spaces.Box(-1.0, 1.0, (len(hd.UNDERACTUATED_JOINTS),), np.float32),
        "wrist_history": spaces.Box(-np.inf, np.inf, (HISTORY, 7), np.float32),
        "cloud": spaces.Box(-np.inf, np.inf, (CLOUD_POINTS, 3), np.float32),
        "progress": spaces.Box(0.0, 1.0, (1,), np.float32),
    })


def to_gym_observation(obs: Observation, horizon: int) -> dict:
    return {
        "joints": np.clip(obs.joints_normalised, -1, 1).astype(np.float32),
        "underactuated": np.clip(obs.underactuated_normalised, -1, 1).astype(np.float32),
        "wrist_history": obs.wrist_history.astype(np.float32),
        "cloud": obs.cloud.astype(np.float32),
        "progress": np.array([min(obs.step / horizon, 1.0)], np.float32),
    }


def split_finger_state(finger_state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(actuated 18, under-actuated 4) positions from the station's 44-D finger_state."""
    q = np.asarray(finger_state)[:N_FINGER]
    return q[_ACT_IDX], q[_UND_IDX]


def make_observation(finger_state, targets, wrist_pose, wrist_history, cloud, step) -> Observation:
    joints, under = split_finger_state(finger_state)
    return Observation(joints=joints, underactuated=under, targets=np.asarray(targets, dtype=float).copy(),
                       wrist_pose=np.asarray(wrist_pose, dtype=float).copy(),
                       wrist_history=np.asarray(wrist_history, dtype=float).reshape(HISTORY, 7).copy(),
                       cloud=cloud, step=int(step))
