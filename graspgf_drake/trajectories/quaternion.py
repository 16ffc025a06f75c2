"""Vectorised unit-quaternion helpers in Drake's order ``[w, x, y, z]``.

Trajectory sampling and the wrist source interpolate many orientations per episode; doing it with
numpy on whole arrays is far cheaper than building a Drake ``Quaternion`` per tick.
"""

from __future__ import annotations

import numpy as np

UNIT_TOLERANCE = 1e-6


def check_pose(name: str, pose, tol: float = UNIT_TOLERANCE) -> np.ndarray:
    """Return ``pose`` as a float (7,) array ``[x,y,z,qw,qx,qy,qz]``; raise naming ``name`` if bad."""
    arr = np.asarray(pose, dtype=float)
    if arr.shape != (7,):
        raise ValueError(f"{name} must have shape (7,) [x,y,z,qw,qx,qy,qz], got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    norm = np.linalg.norm(arr[3:])
    if abs(norm - 1.0) > tol:
        raise ValueError(f"{name} quaternion must be unit (|q| = 1 +- {tol}), got |q| = {norm:.9f}")
    return arr


def check_poses(name: str, poses, tol: float = UNIT_TOLERANCE) -> np.ndarray:
    """Return ``poses`` as a float (K,7) array with K >= 2 and unit quaternions; raise if bad."""
    arr = np.asarray(poses, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 7 or arr.shape[0] < 2:
        raise ValueError(f"{name} must have shape (K, 7) with K >= 2, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.argwhere(~np.isfinite(arr))[0, 0])
        raise ValueError(f"{name} must be finite; row {bad} is {arr[bad]}")
    norms = np.linalg.norm(arr[:, 3:], axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > tol)
    if bad.size:
        raise ValueError(
            f"{name} quaternions must be unit (+- {tol}); row {bad[0]} has |q| = {norms[bad[0]]:.9f}"
        )
    return arr


def multiply(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product ``q1 * q2`` (broadcasts over leading axes)."""
    w1, x1, y1, z1 = np.moveaxis(np.asarray(q1, float), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(q2, float), -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion."""
    q = np.asarray(q, float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def from_axis_angle(axis: np.ndarray, angle) -> np.ndarray:
    """Quaternion(s) rotating by ``angle`` about unit ``axis`` (both broadcast)."""
    axis = np.asarray(axis, float)
    half = 0.5 * np.asarray(angle, float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def relative_axis_angle(q0: np.ndarray, q1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-frame axis and angle in [0, pi] of the shortest rotation taking ``q0`` to ``q1``.

    ``q1 = from_axis_angle(axis, angle) * q0``. Where the angle is ~0 the axis is +x (any works).
    """
    dq = multiply(q1, conjugate(q0))
    dq = np.where(dq[..., :1] < 0.0, -dq, dq)  # shortest path
    sin_half = np.linalg.norm(dq[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(sin_half, np.clip(dq[..., 0], -1.0, 1.0))
    safe = sin_half > 1e-12
    axis = np.where(safe[..., None], dq[..., 1:] / np.where(safe, sin_half, 1.0)[..., None], 0.0)
    axis = np.where(safe[..., None], axis, np.array([1.0, 0.0, 0.0]))
    return axis, angle


def slerp(q0: np.ndarray, q1: np.ndarray, s) -> np.ndarray:
    """Shortest-path spherical interpolation; ``s`` may be an array of fractions (any real)."""
    s = np.asarray(s, float)
    axis, angle = relative_axis_angle(q0, q1)
    out = multiply(from_axis_angle(axis, s * angle), q0)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def angle_between(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Rotation angle (rad, in [0, pi]) between orientations ``q0`` and ``q1``."""
    dot = np.abs(np.sum(np.asarray(q0, float) * np.asarray(q1, float), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))
