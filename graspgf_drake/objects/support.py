"""Support spheres on the resting face: Drake's point contact returns one contact point per pair
of geometries, so a flat face on the table rocks and creeps. A few 1 mm spheres spread over the
face's support polygon (tangent to the table in the rest pose) give a stable multi-point support.
"""
from __future__ import annotations

import numpy as np
import trimesh

from graspgf_drake.objects.sampling import farthest_point_sampling

SUPPORT_RADIUS = 1e-3
FLAT_TOLERANCE = 1e-3  # hull vertices this close to the lowest z form the resting face
MAX_SUPPORTS = 8


def support_sphere_centres(mesh: trimesh.Trimesh, radius: float = SUPPORT_RADIUS,
                           max_count: int = MAX_SUPPORTS) -> np.ndarray:
    """(k, 3) sphere centres in O: k = 0 on a point, 2 at the ends of a resting edge, else <= max_count."""
    hull = mesh.convex_hull
    vertices = np.asarray(hull.vertices)
    zmin = vertices[:, 2].min()
    low = vertices[vertices[:, 2] < zmin + FLAT_TOLERANCE][:, :2]
    if len(low) < 2:
        return np.zeros((0, 3))  # rests on a point
    centred = low - low.mean(axis=0)
    _, spread, axes = np.linalg.svd(centred, full_matrices=False)
    if len(low) == 2 or spread[-1] < 1e-4 * spread[0]:  # rests on an edge: one sphere at each end
        along = centred @ axes[0]
        if np.ptp(along) < 4 * radius:
            return np.zeros((0, 3))
        ends = low[[np.argmin(along), np.argmax(along)]]
        ends = ends + radius * np.sign(low.mean(axis=0) - ends) * np.abs(axes[0])
        return np.c_[ends, np.full(2, zmin + radius)]
    pts = np.c_[low, np.zeros(len(low))]
    chosen = pts[farthest_point_sampling(pts, min(max_count, len(pts)), np.random.default_rng(0))][:, :2]
    centroid = low.mean(axis=0)
    inward = centroid - chosen
    norm = np.linalg.norm(inward, axis=1, keepdims=True)
    chosen = chosen + radius * inward / np.maximum(norm, 1e-12)
    return np.c_[chosen, np.full(len(chosen), zmin + radius)]
