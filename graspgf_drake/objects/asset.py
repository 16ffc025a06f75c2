"""The built-object record shared by every consumer of the object library.

Kept in its own module so that grasp, task and station code can import the type without
pulling in trimesh/coacd.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

CLOUD_POINTS = 1024  # points of every object's surface cloud (the paper's o)


class MeshError(ValueError):
    """A mesh file that cannot become an object; carries the file and the reason."""

    def __init__(self, path: Path | str, reason: str):
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


@dataclass(frozen=True)
class ObjectAsset:
    """A simulation-ready object in its own frame O (origin at the COM, resting pose = identity)."""

    name: str  # unique, stable id, e.g. "cylinder_007", "ycb_005_tomato_soup_can"
    category: str  # e.g. "cylinder", "mug", "ycb_can"
    source: str  # "procedural" | "ycb" | "folder"
    mesh_path: Path  # OBJ in metres, frame O (watertight unless build_info says otherwise)
    sdf_path: Path  # SDFormat model "<name>" with a single link named "object"
    mass: float
    com: np.ndarray  # (3,) ~0 in O
    inertia: np.ndarray  # (3,3) about the COM, expressed in O
    cloud: np.ndarray  # (1024, 3) float32 farthest-point-sampled surface points in O
    rest_height: float  # z of O's origin when resting upright on the table (= -min z of the mesh)
    extents: np.ndarray  # (3,) bounding-box size
    # (4, 4) file coordinates -> O: scale, centre at the COM, turn into the resting pose
    # (builder.py; identity rotation part when the file orientation is kept)
    file_transform: np.ndarray | None = None
