"""Turn an arbitrary triangle mesh into a clean, metric, COM-centred solid with mass properties.

Every failure raises `MeshError(path, reason)` so a bad file in a user folder is named, not hidden.
"""
from __future__ import annotations

import io
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from graspgf_drake.objects.asset import MeshError

log = logging.getLogger(__name__)

MM_THRESHOLD = 2.0  # a largest extent above this many "metres" means the file is in millimetres
DEGENERATE_RATIO = 1e-6  # smallest/largest principal spread below this: points on a line or plane


@dataclass
class ProcessedMesh:
    """A mesh in frame O plus what was done to it (for the build log)."""

    mesh: trimesh.Trimesh  # COM-centred, metres
    mass: float
    inertia: np.ndarray  # (3, 3) about the COM
    density: float  # after clipping the mass
    watertight: bool
    mass_from: str  # "mesh" | "convex_hull"
    scale: float  # factor applied to the file's coordinates
    notes: list[str] = field(default_factory=list)


def load_mesh_file(path: Path | str) -> trimesh.Trimesh:
    """Read OBJ/STL/PLY/... as one triangle mesh; MeshError naming the file on any problem."""
    path = Path(path)
    if not path.is_file():
        raise MeshError(path, "cannot read: file does not exist")
    if path.stat().st_size == 0:
        raise MeshError(path, "cannot read: empty file")
    try:
        loaded = _load_with_trimesh(path)
    except Exception as exc:  # trimesh raises many types for unparsable files
        raise MeshError(path, f"cannot read: {type(exc).__name__}: {exc}") from exc
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(path, f"cannot read: loader returned {type(loaded).__name__}, not a triangle mesh")
    return check_mesh(loaded, path)


TEXT_FORMATS = (".obj", ".off")  # plain-text formats whose bytes we decode ourselves


def _load_with_trimesh(path: Path):
    """trimesh.load, with text formats decoded here (UTF-8, else Latin-1, which maps every byte).

    trimesh falls back to the optional `charset_normalizer` package when a text mesh is not
    UTF-8; decoding first keeps a Latin-1 or garbage file's error ("no faces") the same on every
    machine instead of a missing-module message.
    """
    suffix = path.suffix.lower()
    if suffix not in TEXT_FORMATS:
        return trimesh.load(str(path), force="mesh", process=False)
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return trimesh.load(io.BytesIO(text.encode("utf-8")), file_type=suffix[1:], force="mesh", process=False)


def check_mesh(mesh: trimesh.Trimesh, path: Path | str) -> trimesh.Trimesh:
    """Reject meshes with no faces, non-finite vertices or no volume (all points on a line/plane)."""
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces)
    if len(faces) == 0 or len(vertices) == 0:
        raise MeshError(path, "no faces")
    if not np.all(np.isfinite(vertices)):
        raise MeshError(path, "not finite: vertices contain NaN or inf")
    used = vertices[np.unique(faces)]
    spread = np.linalg.svd(used - used.mean(axis=0), compute_uv=False)
    if spread[0] <= 0 or spread[-1] / spread[0] < DEGENERATE_RATIO:
        raise MeshError(path, "zero volume/degenerate: vertices lie on a line or a plane")
    return mesh


def repair(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Merge duplicate vertices, drop degenerate faces, fill holes and make winding outward."""
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True, validate=True)
    mesh.merge_vertices()
    trimesh.repair.fill_holes(mesh)
    trimesh.repair.fix_winding(mesh)
    trimesh.repair.fix_inversion(mesh)
    trimesh.repair.fix_normals(mesh)
    return mesh


def process_mesh(
    mesh: trimesh.Trimesh,
    path: Path | str,
    density: float = 400.0,
    mass_range: tuple[float, float] = (0.03, 0.5),
) -> ProcessedMesh:
    """Repair, scale to metres, recentre at the COM and compute mass/inertia from a density.

    The orientation is kept as given (meshes are expected upright, z up). If the mesh is not
    watertight after repair its volume is meaningless, so the convex hull gives the mass properties.
    """
    check_mesh(mesh, path)
    notes: list[str] = []
    mesh = repair(mesh)
    check_mesh(mesh, path)
    scale = 1.0
    if float(np.max(mesh.extents)) > MM_THRESHOLD:
        scale = 1e-3
        mesh.apply_scale(scale)
        notes.append(f"largest extent > {MM_THRESHOLD}: assumed millimetres, scaled by 1e-3")
    watertight = bool(mesh.is_watertight and mesh.volume > 0)
    if watertight:
        solid, mass_from = mesh, "mesh"
    else:
        try:
            solid = mesh.convex_hull
        except Exception as exc:
            raise MeshError(path, f"zero volume/degenerate: convex hull failed ({exc})") from exc
        mass_from = "convex_hull"
        msg = "not watertight after repair: mass properties from the convex hull"
        notes.append(msg)
        log.warning("%s: %s", path, msg)
    volume = float(solid.volume)
    if not np.isfinite(volume) or volume <= 1e-12:
        raise MeshError(path, f"zero volume/degenerate: volume {volume:.3g} m^3")
    com = np.asarray(solid.center_mass, dtype=np.float64)
    mesh.apply_translation(-com)
    solid = mesh if watertight else mesh.convex_hull
    lo, hi = mass_range
    mass = float(np.clip(density * volume, lo, hi))
    used_density = mass / volume
    if not np.isclose(used_density, density):
        notes.append(f"mass clipped to {mass:.3f} kg: density {density:g} -> {used_density:.1f} kg/m^3")
    inertia = np.asarray(solid.moment_inertia, dtype=np.float64) * used_density
    inertia = 0.5 * (inertia + inertia.T)
    if not np.all(np.linalg.eigvalsh(inertia) > 0):
        raise MeshError(path, "zero volume/degenerate: inertia not positive definite")
    return ProcessedMesh(mesh, mass, inertia, used_density, watertight, mass_from, scale, notes)
