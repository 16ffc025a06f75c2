"""The residual policy's input vector, built from arrays (batched over envs on the first axis).

Layout (every entry clipped to (-1, 1)): ``[J (18, normalised), J^u (4, normalised), H (5 x 7:
wrist position + wxyz quaternion in W, oldest first), extra (18: a^p, or J* normalised for
PPO(Goal), or nothing for PPO), points (P x 3: the object cloud in the *current* wrist frame)]``.
The P points are a subset of the episode's 1024, drawn once per episode (:func:`draw_subset`).
"""

from __future__ import annotations

import numpy as np

from graspgf_drake import hand_description as hd


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) wxyz unit quaternions -> (..., 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def cloud_in_wrist(cloud_W: np.ndarray, wrist_pose: np.ndarray) -> np.ndarray:
    """Points (B, N, 3) in W -> in the wrist frame of ``wrist_pose`` (B, 7): R^T (p - t)."""
    wrist_pose = np.asarray(wrist_pose, dtype=float)
    R = quat_to_matrix(wrist_pose[:, 3:])
    return np.einsum("bnj,bji->bni", np.asarray(cloud_W, dtype=float) - wrist_pose[:, None, :3], R)


def draw_subset(rng: np.random.Generator, n_cloud: int, points: int) -> np.ndarray:
    return np.sort(rng.choice(n_cloud, size=points, replace=points > n_cloud))


def build_obs(joints_n: np.ndarray, under_n: np.ndarray, history: np.ndarray, cloud_W: np.ndarray,
              subset: np.ndarray, extra: np.ndarray | None = None) -> np.ndarray:
    """(B, obs_dim) float32. ``joints_n``/``under_n`` normalised, ``history`` (B, 5, 7) in W (its last
    entry is the current wrist pose), ``cloud_W`` (B, N, 3), ``subset`` (B, P) point indices,
    ``extra`` (B, 18) or None."""
    b = joints_n.shape[0]
    history = np.asarray(history, dtype=float).reshape(b, -1, 7)
    pts = np.take_along_axis(np.asarray(cloud_W, dtype=float), np.asarray(subset)[..., None], axis=1)
    pts = cloud_in_wrist(pts, history[:, -1])
    parts = [joints_n, under_n, history.reshape(b, -1)] + ([] if extra is None else [extra]) + [pts.reshape(b, -1)]
    return np.clip(np.concatenate(parts, axis=1), -1.0, 1.0).astype(np.float32)


def joints_from_normalised(joints_n: np.ndarray) -> np.ndarray:
    return hd.denormalise_joints(np.asarray(joints_n, dtype=float))
