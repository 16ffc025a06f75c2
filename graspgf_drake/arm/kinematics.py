"""Arm-only kinematics of the UR10e: an internal plant for IK, and the start-of-episode wrist IK.

The IK plant holds only the arm (welded at the base pose), so IK and differential IK are
independent of the hand / object plant they command. The wrist frame is ``ur10e_hand_mount``,
where the hand's ``rh_wrist`` is welded with the identity: a wrist pose is a hand-mount pose.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import Solve

from graspgf_drake.arm import ur10e_description as ur
from graspgf_drake.poses import as_rigid_transform, pose_from_rigid_transform, rotation_angle

# Farthest a wrist (hand mount) can be from the shoulder joint: |a2| + |a3| + wrist offsets.
_REACH = float(abs(ur.DH_A[1]) + abs(ur.DH_A[2]) + np.hypot(ur.DH_D[3], ur.DH_D[4])
               + ur.DH_D[5] + ur.ADAPTER_LENGTH)


class WristIKError(ValueError):
    """No joint configuration puts the hand mount at the requested pose."""


class ArmKinematics:
    """A finalized arm-only MultibodyPlant with its base at ``X_WB``, plus a scratch context."""

    def __init__(self, X_WB=None):
        self.X_WB = as_rigid_transform(ur.DEFAULT_BASE_POSE if X_WB is None else X_WB)
        self.plant = MultibodyPlant(time_step=0.0)
        (self.model,) = Parser(self.plant).AddModels(str(ur.ur10e_sdf_path()))
        self.plant.WeldFrames(self.plant.world_frame(), self.plant.GetFrameByName(ur.BASE_LINK, self.model),
                              self.X_WB)
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        self.wrist_frame = self.plant.GetFrameByName(ur.HAND_MOUNT_FRAME, self.model)
        self.shoulder_W = self.X_WB.multiply(np.array([0.0, 0.0, ur.DH_D[0]]))

    def wrist_pose(self, q) -> RigidTransform:
        """X_W(hand mount) at joint positions ``q``."""
        self.plant.SetPositions(self.context, np.asarray(q, dtype=float))
        return self.wrist_frame.CalcPoseInWorld(self.context)

    def wrist_jacobian(self, q) -> np.ndarray:
        """6x6 spatial-velocity Jacobian of the hand mount in W (rows: angular, translational)."""
        self.plant.SetPositions(self.context, np.asarray(q, dtype=float))
        return self.plant.CalcJacobianSpatialVelocity(
            self.context, JacobianWrtVariable.kV, self.wrist_frame, np.zeros(3),
            self.plant.world_frame(), self.plant.world_frame())


@lru_cache(maxsize=8)
def _cached_kinematics(base_pose: tuple) -> ArmKinematics:
    return ArmKinematics(np.array(base_pose))


def arm_kinematics(X_WB=None) -> ArmKinematics:
    """A shared :class:`ArmKinematics` for base pose ``X_WB`` (building a plant costs ~20 ms)."""
    X = as_rigid_transform(ur.DEFAULT_BASE_POSE if X_WB is None else X_WB)
    return _cached_kinematics(tuple(np.round(pose_from_rigid_transform(X), 12)))


def _seeds(q_seed) -> list[np.ndarray]:
    """The caller's seed first, then the home pose and its shoulder-pan turns (deterministic)."""
    seeds = [] if q_seed is None else [np.asarray(q_seed, dtype=float)]
    home = ur.HOME_POSITIONS
    for dq1 in (0.0, np.pi / 2, -np.pi / 2, np.pi):
        seeds.append(home + np.array([dq1, 0, 0, 0, 0, 0]))
    return seeds


def solve_wrist_ik(wrist_pose_W, X_WB=None, q_seed=None, position_tolerance: float = 1e-4,
                   angle_tolerance: float = 1e-3) -> np.ndarray:
    """Joint positions (6,) that put the hand mount (= ``rh_wrist``) at ``wrist_pose_W``.

    ``wrist_pose_W`` and ``X_WB`` are 7-vector poses or RigidTransforms (``X_WB`` defaults to
    DEFAULT_BASE_POSE). Drake's InverseKinematics with position/orientation constraints and the
    joint limits; the cost keeps the solution near ``q_seed`` (default HOME_POSITIONS) so an
    episode starts on the same elbow-up branch. Raises WristIKError if no seed converges.
    """
    X_WE = as_rigid_transform(wrist_pose_W)
    kin = arm_kinematics(X_WB)
    if q_seed is not None:
        q_seed = np.asarray(q_seed, dtype=float)
        if q_seed.shape != (ur.NUM_JOINTS,) or not np.all(np.isfinite(q_seed)):
            raise ValueError(f"q_seed must be 6 finite joint angles, got {q_seed!r}")
    dist = float(np.linalg.norm(X_WE.translation() - kin.shoulder_W))
    if dist > _REACH:
        raise WristIKError(f"wrist pose {pose_from_rigid_transform(X_WE).round(4).tolist()} is {dist:.3f} m from "
                           f"the UR10e shoulder at {kin.shoulder_W.round(3).tolist()}; the reach is {_REACH:.3f} m")
    world = kin.plant.world_frame()
    tol = np.full(3, position_tolerance)
    for seed in _seeds(q_seed):
        ik = InverseKinematics(kin.plant, kin.plant.CreateDefaultContext(), with_joint_limits=True)
        q = ik.q()
        ik.AddPositionConstraint(kin.wrist_frame, np.zeros(3), world, X_WE.translation() - tol,
                                 X_WE.translation() + tol)
        ik.AddOrientationConstraint(world, X_WE.rotation(), kin.wrist_frame, RotationMatrix(),
                                    angle_tolerance)
        ik.prog().AddQuadraticErrorCost(np.eye(ur.NUM_JOINTS), seed, q)
        result = Solve(ik.prog(), np.clip(seed, ur.POSITION_LOWER, ur.POSITION_UPPER))
        if not result.is_success():
            continue
        q_sol = result.GetSolution(q)
        X = kin.wrist_pose(q_sol)
        if (np.linalg.norm(X.translation() - X_WE.translation()) <= 2 * position_tolerance * np.sqrt(3)
                and rotation_angle(X.rotation(), X_WE.rotation()) <= 2 * angle_tolerance):
            return q_sol
    raise WristIKError(f"no UR10e configuration reaches wrist pose {pose_from_rigid_transform(X_WE).round(4).tolist()} "
                       f"({dist:.3f} m from the shoulder) within {position_tolerance} m / {angle_tolerance} rad "
                       f"from {len(_seeds(q_seed))} seeds")
