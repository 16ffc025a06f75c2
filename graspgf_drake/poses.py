"""Conversions between the project's 7-vector poses ``[x, y, z, qw, qx, qy, qz]`` and Drake transforms.

One implementation for the whole project; APIs accept either form so callers can pass trajectory
rows straight in. ``pose_to_vector`` / ``vector_to_pose`` are the short names used outside the arm.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix


def as_rigid_transform(pose) -> RigidTransform:
    """A RigidTransform from a RigidTransform or a 7-vector pose (the quaternion is normalised)."""
    if isinstance(pose, RigidTransform):
        return pose
    p = np.asarray(pose, dtype=float)
    if p.shape != (7,) or not np.all(np.isfinite(p)):
        raise ValueError(f"a pose must be a RigidTransform or 7 finite numbers [x,y,z,qw,qx,qy,qz], got {pose!r}")
    n = np.linalg.norm(p[3:])
    if n < 1e-6:
        raise ValueError(f"pose {pose!r} has a zero quaternion")
    return RigidTransform(Quaternion(p[3:] / n), p[:3])


def pose_from_rigid_transform(X: RigidTransform) -> np.ndarray:
    """The 7-vector pose of ``X`` (quaternion with qw >= 0)."""
    q = X.rotation().ToQuaternion().wxyz()
    if q[0] < 0:
        q = -q
    return np.concatenate([X.translation(), q])


def rotation_angle(R_a: RotationMatrix, R_b: RotationMatrix) -> float:
    """Angle (rad) of the rotation taking orientation ``R_a`` to ``R_b``."""
    return float(R_a.InvertAndCompose(R_b).ToAngleAxis().angle())


pose_to_vector = pose_from_rigid_transform
vector_to_pose = as_rigid_transform


def object_rest_pose(obj, xy=(0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
    """The object's resting pose on the table (its stable pose turned by ``yaw`` about z, moved by ``xy``)."""
    X = RigidTransform(RotationMatrix.MakeZRotation(yaw), [xy[0], xy[1], obj.rest_height])
    return pose_to_vector(X)


def grasp_world_pose(object_pose: np.ndarray, wrist_pos_O: np.ndarray, wrist_quat_O: np.ndarray) -> np.ndarray:
    """The wrist pose in W of a grasp stored in the object frame O, for the object at ``object_pose``."""
    X_WO = vector_to_pose(object_pose)
    X_OH = vector_to_pose(np.concatenate([wrist_pos_O, wrist_quat_O]))
    return pose_to_vector(X_WO @ X_OH)


def cloud_in_world(object_pose: np.ndarray, cloud_O: np.ndarray) -> np.ndarray:
    """Object points from O into W."""
    X = vector_to_pose(object_pose)
    return cloud_O @ X.rotation().matrix().T + X.translation()
