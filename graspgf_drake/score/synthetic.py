"""Small synthetic grasp data sets for development and tests, until synthesised grasps exist.

Objects are random boxes and spheres (1024 surface points in O). Each object gets its own "grasp"
joint vector, a fixed function of its shape parameters, plus a little per-example noise; wrist poses
are random orientations at a shape-dependent stand-off. So J* depends on the condition and a model
that ignores the cloud cannot fit the data.
"""

from __future__ import annotations

import numpy as np

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps.dataset import CLOUD_POINTS, GraspDataset


def _box_cloud(rng, ext) -> np.ndarray:
    p = rng.uniform(-0.5, 0.5, (CLOUD_POINTS, 3)) * ext
    face = rng.integers(0, 3, CLOUD_POINTS)
    sign = rng.choice([-0.5, 0.5], CLOUD_POINTS)
    p[np.arange(CLOUD_POINTS), face] = sign * ext[face]
    return p


def _sphere_cloud(rng, r) -> np.ndarray:
    v = rng.normal(size=(CLOUD_POINTS, 3))
    return r * v / np.linalg.norm(v, axis=1, keepdims=True)


def random_quat(rng, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q * np.sign(q[:, :1])


def make_dataset(n_objects: int = 4, grasps_per_object: int = 16, seed: int = 0, noise: float = 0.02) -> GraspDataset:
    """A GraspDataset of boxes/spheres whose normalised grasp joints are a function of the shape."""
    rng = np.random.default_rng(seed)
    mix = np.random.default_rng(12345).normal(size=(4, 18))  # fixed shape -> joints map
    clouds, params = [], []
    for k in range(n_objects):
        if k % 2 == 0:
            ext = rng.uniform(0.04, 0.12, 3)
            clouds.append(_box_cloud(rng, ext))
            params.append([*(ext - 0.08) / 0.04, 1.0])
        else:
            r = rng.uniform(0.025, 0.06)
            clouds.append(_sphere_cloud(rng, r))
            params.append([(2 * r - 0.08) / 0.04] * 3 + [-1.0])
    params = np.asarray(params)
    base = 0.8 * np.tanh(params @ mix)                                # (M, 18) in (-0.8, 0.8)
    obj = np.repeat(np.arange(n_objects), grasps_per_object)
    jn = np.clip(base[obj] + noise * rng.normal(size=(len(obj), 18)), -0.99, 0.99)
    dirs = rng.normal(size=(len(obj), 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    size = np.array([np.abs(c).max() for c in clouds])
    pos = dirs * (size[obj] + 0.05)[:, None]
    names = np.array([f"synthetic_{k:03d}" for k in range(n_objects)])
    poses = np.tile([0.0, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0], (n_objects, 1))
    return GraspDataset(hd.denormalise_joints(jn), pos, random_quat(rng, len(obj)), obj, names, poses,
                        np.asarray(clouds, np.float32))
