"""The simulated human of the hardware simulator: where the object lies, the wrist approach, the lift.

:func:`sample_human_task` samples an approach as in training (``sample_wrist_trajectory``) toward a
side wrap grasp (:func:`side_grasp_wrist_pose`) or a given grasp pose; :class:`HumanTask` turns it
into the tracker's poses (approach, then the lift test's hold-rise-hold) and into the same episode
for the pure simulation (``episode_spec``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from graspgf_drake import hand_description as hd
from graspgf_drake.poses import pose_to_vector, vector_to_pose
from graspgf_drake.task.config import LiftTest
from systems.episode import lift_poses


def side_grasp_wrist_pose(obj, object_pose, standoff: float = 0.002, depth: float = 0.12) -> np.ndarray:
    """A side wrap grasp: palm facing the object's +y side, fingers along its +x, thumb up, the object
    ``depth`` along the fingers from the wrist and ``standoff`` off the palm (lifts cylinder_000)."""
    R_OH = RotationMatrix(np.column_stack([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]))
    offset = np.array([0.0, -(0.5 * obj.extents[1] + hd.LINK_BY_NAME[hd.PREFIX + "palm"].geometry[0].size[1] / 2
                              + standoff), depth])
    X_OH = RigidTransform(R_OH, -(R_OH.matrix() @ offset))
    return pose_to_vector(vector_to_pose(object_pose) @ X_OH)


@dataclass
class HumanTask:
    """What the simulated human does: the object's pose, the approach (ticks), then a lift."""

    object_pose: np.ndarray
    approach: np.ndarray               # (T+1, 7) wrist poses at the policy ticks, ending at the grasp
    cloud_W: np.ndarray                # (1024, 3)
    goal_joints: np.ndarray | None = None
    initial_joints: np.ndarray = field(default_factory=hd.open_hand)
    lift_height: float = 0.2

    def tracker_poses(self, dt: float) -> np.ndarray:
        """Approach, then the lift test's hold-rise-hold (systems.episode.lift_poses)."""
        return np.vstack([self.approach, lift_poses(self.approach[-1], dt, LiftTest(height=self.lift_height))[1:]])

    def episode_spec(self):
        """The same episode for the pure simulation (GraspEpisode)."""
        from graspgf_drake.task.spec import EpisodeSpec
        return EpisodeSpec(object_pose=self.object_pose, trajectory=self.approach, cloud=self.cloud_W,
                           initial_joints=self.initial_joints, goal_joints=self.goal_joints)


def sample_human_task(obj, rng: np.random.Generator, goal_joints=None, grasp_wrist_pose=None,
                      xy=(0.0, 0.0)) -> HumanTask:
    """Object at rest at ``xy``; approach sampled as in training towards ``grasp_wrist_pose``
    (default :func:`side_grasp_wrist_pose`), one unmixed pattern (the evaluation setting)."""
    from graspgf_drake.poses import cloud_in_world, object_rest_pose
    from graspgf_drake.hand_fk import HandFK
    from graspgf_drake.task.scripted import power_grasp_posture
    from graspgf_drake.trajectories import load_default_patterns, sample_wrist_trajectory

    goal = power_grasp_posture() if goal_joints is None else np.asarray(goal_joints, float)
    object_pose = object_rest_pose(obj, xy=xy)
    final = side_grasp_wrist_pose(obj, object_pose) if grasp_wrist_pose is None else np.asarray(grasp_wrist_pose)
    tips = HandFK().fingertips(final, goal)
    pats = load_default_patterns()
    approach = sample_wrist_trajectory(rng, final, tips.mean(axis=0), pats.split("train"), pats.rotation_change,
                                       mix=False)
    return HumanTask(object_pose, approach, cloud_in_world(object_pose, obj.cloud.astype(float)), goal)
