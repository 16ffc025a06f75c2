"""Verifies grasp candidates in the Drake plant with the paper's lift test.

A candidate (J*, wrist pose in the object frame) is tried on the object resting on the table:
the hand starts at the wrist pose with the fingers at a pre-grasp opening (part-way between the
open hand and J*), the scripted closer drives the joint targets to J* over ``close_steps`` ticks,
then the lift test (flexion joints close 0.1 rad more, the wrist lifts) decides. Each candidate is
tried twice (as the paper re-evaluates twice), the second time with the wrist displaced from the
candidate by a few millimetres and turned slightly relative to the object, so a grasp that only
works by numerical luck of one exact placement is rejected.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform

from graspgf_drake import hand_description as hd
from graspgf_drake.poses import cloud_in_world, grasp_world_pose, object_rest_pose, pose_to_vector, vector_to_pose
from graspgf_drake.scenario import Scenario
from graspgf_drake.task.scripted import CloseToJoints
from graspgf_drake.task.spec import EpisodeResult, EpisodeSpec
from systems.episode import GraspEpisode


@dataclass
class VerifyConfig:
    pregrasp_opening: float = 0.5     # J_pre = J* + opening * (open_hand - J*)
    close_steps: int = 16
    horizon: int = 20                 # ticks before the lift test
    second_trial_shift: float = 0.003  # m, wrist displacement for the second trial
    second_trial_rotation: float = 0.03  # rad, wrist rotation (random axis) for the second trial


class GraspVerifier:
    """Holds one task Diagram per object and runs lift tests of candidates on it."""

    def __init__(self, obj, scenario: Scenario | None = None, config: VerifyConfig | None = None):
        self.obj = obj
        self.config = config or VerifyConfig()
        scenario = scenario or Scenario()
        self.closer = CloseToJoints(close_steps=self.config.close_steps, horizon=self.config.horizon,
                                    action_base=scenario.task.action_base, action_scale=scenario.task.action_scale)
        self.episode = GraspEpisode(scenario, obj, policy=self.closer)

    def trial(self, joints: np.ndarray, wrist_pos_O: np.ndarray, wrist_quat_O: np.ndarray,
              object_pose: np.ndarray, wrist_offset: RigidTransform | None = None) -> EpisodeResult:
        """One lift test; ``wrist_offset`` (in the wrist frame) displaces the hand from the candidate."""
        c = self.config
        joints = np.clip(np.asarray(joints, float), hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
        wrist = grasp_world_pose(object_pose, wrist_pos_O, wrist_quat_O)
        if wrist_offset is not None:
            wrist = pose_to_vector(vector_to_pose(wrist) @ wrist_offset)
        pre = np.clip(joints + c.pregrasp_opening * (hd.open_hand() - joints), hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
        spec = EpisodeSpec(object_pose=object_pose, trajectory=np.stack([wrist, wrist]),
                           cloud=cloud_in_world(object_pose, self.obj.cloud.astype(float)),
                           initial_joints=pre, goal_joints=joints)
        self.episode.reset(spec)
        return self.episode.run(horizon=c.horizon)

    def verify(self, joints, wrist_pos_O, wrist_quat_O, rng: np.random.Generator | None = None,
               trials: int = 2) -> tuple[bool, list[EpisodeResult]]:
        """Run up to ``trials`` lift tests; stop at the first failure. Returns (all passed, results)."""
        rng = rng or np.random.default_rng(0)
        results = []
        pose = object_rest_pose(self.obj)
        for k in range(trials):
            offset = None
            if k > 0:
                d = rng.normal(size=3)
                axis = rng.normal(size=3)
                offset = RigidTransform(
                    AngleAxis(self.config.second_trial_rotation, axis / np.linalg.norm(axis)),
                    d * self.config.second_trial_shift / max(np.linalg.norm(d), 1e-9))
            r = self.trial(joints, wrist_pos_O, wrist_quat_O, pose, offset)
            results.append(r)
            if not r.success:
                return False, results
        return True, results
