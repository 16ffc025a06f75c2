"""Per-episode human wrist trajectories, following the paper's appendix "Human Wrist Trajectory
Generation".

Given a graspable final wrist pose, the trajectory starts 0.15-0.2 m back along the direction from
the fingertip centre to the wrist (deviated by up to 20 deg), starts rotated away from the final
orientation by a fraction of a sampled human rotation change, and moves along a (mixed)
normalised human pattern (see :mod:`.patterns`), so the episode always ends exactly at the grasp.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.common.eigen_geometry import Quaternion

from . import quaternion as quat
from .patterns import POLICY_DT

_START_MARGIN = 0.02  # the initial wrist stays this far above min_height
_MAX_DIRECTION_TRIES = 64


def _check_vector(name, value, size):
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr


def _check_patterns(patterns):
    arr = np.asarray(patterns, dtype=float)
    if arr.ndim != 3 or arr.shape[0] < 1 or arr.shape[1] < 2 or arr.shape[2] != 3:
        raise ValueError(f"patterns must have shape (n, ticks >= 2, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("patterns must be finite")
    return arr


def _check_rotation_change(rotation_change):
    arr = np.asarray(rotation_change, dtype=float)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] != 3:
        raise ValueError(f"rotation_change must have shape (m, 3) [roll, pitch, yaw], got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("rotation_change must be finite")
    return arr


def _rotate_towards(direction, angle, azimuth):
    """``direction`` tilted by ``angle`` about a perpendicular axis chosen by ``azimuth``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(direction, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(direction, e1)
    perp = np.cos(azimuth) * e1 + np.sin(azimuth) * e2
    return np.cos(angle) * direction + np.sin(angle) * perp


def sample_start_position(rng, final_position, approach_direction, approach_distance=(0.15, 0.2),
                          max_deviation_deg=20.0, min_height=0.03):
    """Initial wrist position ``final + L * d'`` with ``L ~ U(approach_distance)`` and ``d'`` within
    ``max_deviation_deg`` of the unit ``approach_direction`` (deviation angle ~ U(0, max)).

    Draws that would start below ``min_height + 0.02`` are re-sampled; if none of 64 draws is high
    enough, the direction is tilted up by the full allowed deviation at the longest distance, and
    only if even that is too low is the height clamped (the one case that breaks the 20 deg bound).
    """
    lo, hi = approach_distance
    if not 0.0 < lo <= hi:
        raise ValueError(f"approach_distance must satisfy 0 < lo <= hi, got {approach_distance}")
    if not 0.0 <= max_deviation_deg < 90.0:
        raise ValueError(f"max_deviation_deg must be in [0, 90), got {max_deviation_deg}")
    max_dev = np.deg2rad(max_deviation_deg)
    floor = min_height + _START_MARGIN
    for _ in range(_MAX_DIRECTION_TRIES):
        d = _rotate_towards(approach_direction, rng.uniform(0.0, max_dev), rng.uniform(0, 2 * np.pi))
        start = final_position + rng.uniform(lo, hi) * d
        if start[2] >= floor:
            return start
    up = np.array([0.0, 0.0, 1.0])
    to_up = np.arccos(np.clip(approach_direction @ up, -1.0, 1.0))
    d = approach_direction
    if 1e-9 < to_up < np.pi - 1e-9:  # tilt towards +z inside the allowed cone
        tilt = up - (approach_direction @ up) * approach_direction
        tilt /= np.linalg.norm(tilt)
        a = min(max_dev, to_up)
        d = np.cos(a) * approach_direction + np.sin(a) * tilt
    start = final_position + (hi if d[2] >= 0 else lo) * d
    start[2] = max(start[2], floor)
    return start


def initial_orientation(final_quaternion, delta, rotation_fraction=None):
    """Initial wrist quaternion given the final one and a rotation change ``delta`` (roll, pitch, yaw).

    The paper sets each initial Euler angle to ``A_target * (1 - delta / (2 pi))``, i.e. the wrist
    turns by ``A_target * delta / (2 pi)`` per axis on the way in. Made a proper rotation: with
    ``offset = f * delta`` (``f = |A_target| / (2 pi)`` per axis, A_target = roll-pitch-yaw of the final
    orientation in W, when ``rotation_fraction`` is None; else the given constant fraction), the
    wrist's own frame turns by ``R_off = RollPitchYaw(offset)`` during the reach:
    ``R_WF = R_W0 * R_off``, so ``R_W0 = R_WF * R_off^T``.
    """
    q_f = np.asarray(final_quaternion, float)
    delta = np.asarray(delta, float)
    if rotation_fraction is None:
        target_rpy = RollPitchYaw(Quaternion(q_f / np.linalg.norm(q_f))).vector()
        fraction = np.abs(target_rpy) / (2.0 * np.pi)
    else:
        if not 0.0 <= rotation_fraction <= 1.0:
            raise ValueError(f"rotation_fraction must be in [0, 1] or None, got {rotation_fraction}")
        fraction = np.full(3, float(rotation_fraction))
    q_off = RollPitchYaw(fraction * delta).ToQuaternion().wxyz()
    q0 = quat.multiply(q_f, quat.conjugate(q_off))
    return q0 / np.linalg.norm(q0)


def fit_rotation_gamma(rotation_change) -> tuple[float, float, float]:
    """(shape, loc, scale) of a gamma distribution fitted to the pooled |per-axis rotation change|,
    as the paper's released code fits its human rotation changes (scipy.stats.gamma.fit)."""
    from scipy.stats import gamma
    data = np.abs(_check_rotation_change(rotation_change)).ravel()
    return tuple(float(x) for x in gamma.fit(data))


def gamma_euler_orientations(rng, final_quaternion, gamma_params, ticks: int) -> np.ndarray:
    """Orientations (ticks, 4) of the released code's rotation: the final roll-pitch-yaw angles
    taken in [0, 2 pi), the start angles ``A * (1 - delta / (2 pi))`` with ``delta`` ~ the fitted
    gamma per axis, and the angles interpolated linearly in time (paper, appendix "Human Wrist
    Trajectory Generation"; the last row is the final orientation itself)."""
    from scipy.stats import gamma
    q_f = np.asarray(final_quaternion, float)
    q_f = q_f / np.linalg.norm(q_f)
    target = np.mod(RollPitchYaw(Quaternion(q_f)).vector(), 2.0 * np.pi)
    delta = gamma.rvs(*gamma_params, size=3, random_state=rng)
    start = target * (1.0 - delta / (2.0 * np.pi))
    s = np.linspace(0.0, 1.0, ticks)[:, None]
    angles = start + s * (target - start)
    out = np.array([RollPitchYaw(a).ToQuaternion().wxyz() for a in angles])
    out[-1] = q_f
    return out


def sample_wrist_trajectory(rng: np.random.Generator, final_wrist_pose, fingertip_centre_W, patterns,
                            rotation_change, mix: bool = True, approach_distance=(0.15, 0.2),
                            max_deviation_deg: float = 20.0, min_height: float = 0.03,
                            rotation_fraction: float | None = None,
                            rotation_gamma: tuple[float, float, float] | None = None) -> np.ndarray:
    """Wrist poses (ticks, 7) in W at the policy ticks, ending exactly at ``final_wrist_pose``.

    ``patterns`` (n, ticks, 3) are normalised per axis (0 = start, 1 = end); with ``mix`` the path
    uses ``c * p1 + (1 - c) * p2`` of two random patterns, ``c ~ U(0, 1)`` (training noise), without
    it one random pattern (evaluation). Orientation: with ``rotation_gamma`` (from
    :func:`fit_rotation_gamma`) the released code's gamma offsets on Euler angles, interpolated
    linearly in time (:func:`gamma_euler_orientations`); without it a rotation change sampled from
    ``rotation_change`` scaled by :func:`initial_orientation`, slerped by the mixed pattern's mean
    progress over x, y, z. Intermediate wrist heights are kept >= min(min_height, start z, final z)
    so a z-overshoot cannot dive into the table.
    """
    final = quat.check_pose("final_wrist_pose", final_wrist_pose)
    tips = _check_vector("fingertip_centre_W", fingertip_centre_W, 3)
    patterns = _check_patterns(patterns)
    rotation_change = _check_rotation_change(rotation_change)
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")

    back = final[:3] - tips
    dist = np.linalg.norm(back)
    if dist < 1e-6:
        raise ValueError("fingertip_centre_W coincides with the wrist; no approach direction")
    start_pos = sample_start_position(rng, final[:3], back / dist, approach_distance,
                                      max_deviation_deg, min_height)

    if rotation_gamma is None:
        delta = rotation_change[rng.integers(len(rotation_change))]
        q0 = initial_orientation(final[3:], delta, rotation_fraction)

    if mix:
        i, j = rng.integers(len(patterns), size=2)
        c = rng.uniform(0.0, 1.0)
        pattern = c * patterns[i] + (1.0 - c) * patterns[j]
    else:
        pattern = patterns[rng.integers(len(patterns))]

    poses = np.empty((pattern.shape[0], 7))
    poses[:, :3] = start_pos + pattern * (final[:3] - start_pos)
    z_floor = min(min_height, start_pos[2], final[2])
    poses[:, 2] = np.maximum(poses[:, 2], z_floor)
    if rotation_gamma is None:
        progress = np.clip(pattern.mean(axis=1), 0.0, 1.0)
        poses[:, 3:] = quat.slerp(q0, final[3:], progress)
        poses[0, 3:] = q0
    else:
        poses[:, 3:] = gamma_euler_orientations(rng, final[3:], rotation_gamma, pattern.shape[0])
    poses[0, :3] = start_pos
    poses[-1] = final
    return poses


def lift_trajectory(final_pose, lift_height: float = 0.2, duration: float = 1.0,
                    dt: float = POLICY_DT, profile: str = "min_jerk") -> np.ndarray:
    """Poses (N + 1, 7), N = round(duration / dt), lifting the wrist straight up by ``lift_height``.

    Row 0 is ``final_pose``; the height follows a minimum-jerk profile (``profile="min_jerk"``, no
    jolt to a held object) or rises at constant speed (``"linear"``, the paper's released lift: the
    wrist target climbs 1 m in 1/3 s); the orientation is held.
    """
    if profile not in ("min_jerk", "linear"):
        raise ValueError(f"profile must be 'min_jerk' or 'linear', got {profile!r}")
    pose = quat.check_pose("final_pose", final_pose)
    if not (np.isfinite(lift_height) and lift_height >= 0.0):
        raise ValueError(f"lift_height must be finite and >= 0, got {lift_height}")
    if not (duration > 0.0 and dt > 0.0 and np.isfinite(duration) and np.isfinite(dt)):
        raise ValueError(f"duration and dt must be finite and > 0, got {duration}, {dt}")
    n = max(1, int(round(duration / dt)))
    s = np.linspace(0.0, 1.0, n + 1)
    poses = np.tile(pose, (n + 1, 1))
    poses[:, 2] += lift_height * (s if profile == "linear" else s**3 * (10.0 + s * (-15.0 + 6.0 * s)))
    return poses
