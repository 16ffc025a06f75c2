"""Surface point clouds: dense uniform sampling then farthest point sampling (even coverage)."""
from __future__ import annotations

import numpy as np
import trimesh


def farthest_point_sampling(points: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of `count` points chosen greedily to be farthest from those already chosen."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {points.shape}")
    if count > len(points):
        raise ValueError(f"cannot choose {count} points from {len(points)}")
    chosen = np.empty(count, dtype=np.int64)
    chosen[0] = rng.integers(len(points))
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    for i in range(1, count):
        chosen[i] = int(np.argmax(dist))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[i]], axis=1))
    return chosen


def surface_cloud(mesh: trimesh.Trimesh, count: int = 1024, dense: int = 8192, seed: int | list[int] = 0) -> np.ndarray:
    """(count, 3) float32 points on the mesh surface, deterministic for a given seed."""
    rng = np.random.default_rng(seed)
    dense_points, _ = trimesh.sample.sample_surface(mesh, dense, seed=int(rng.integers(2**31)))
    idx = farthest_point_sampling(dense_points, count, rng)
    return dense_points[idx].astype(np.float32)
