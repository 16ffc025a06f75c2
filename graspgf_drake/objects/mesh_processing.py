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

UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}  # metres per file unit
UNIT_CHOICES = tuple(UNITS) + ("auto",)
SIZE_RANGE = (0.01, 0.5)  # m: a graspable object's largest extent (after scaling) must lie in here
TYPICAL_SIZE = 0.08  # m: when several units give a plausible size, the one nearest this (in log) wins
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
    units: str = "m"  # what the file's numbers were read as: "m" | "cm" | "mm" | "scale <factor>"
    units_guessed: bool = False  # True when `units="auto"` had to guess a unit other than metres
    shift: np.ndarray = field(default_factory=lambda: np.zeros(3))  # p_O = scale * p_file + shift


def _cm(metres: float) -> str:
    return f"{metres * 100:.3g} cm"


def choose_scale(largest: float, path: Path | str, units: str = "m", scale: float | None = None
                 ) -> tuple[float, str, str | None]:
    """(metres per file unit, what the numbers were read as, warning or None) for a mesh whose
    largest extent is `largest` file units; MeshError naming the file when the size is implausible.

    `scale` (a factor) wins over `units`. `units="auto"`: metres when that gives a graspable size
    (SIZE_RANGE), else the one of cm / mm that does (the one nearest TYPICAL_SIZE if both do), with
    a warning naming the file; no unit giving a graspable size is a MeshError.
    """
    lo, hi = SIZE_RANGE
    if scale is not None:
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be a finite number > 0, got {scale!r}")
        factor, read_as = float(scale), f"scale {scale:g}"
    elif units in UNITS:
        factor, read_as = UNITS[units], units
    elif units == "auto":
        if lo <= largest <= hi:
            factor, read_as = 1.0, "m"
        else:
            plausible = [u for u in ("cm", "mm") if lo <= largest * UNITS[u] <= hi]
            if not plausible:
                raise MeshError(path, f"implausible size: largest extent {largest:.4g} file units is "
                                      f"{_cm(largest)} in m, {_cm(largest * 1e-2)} in cm, {_cm(largest * 1e-3)} in mm; "
                                      f"none is a graspable size ({_cm(lo)} to {_cm(hi)}); pass --scale")
            read_as = min(plausible, key=lambda u: abs(np.log(largest * UNITS[u] / TYPICAL_SIZE)))
            factor = UNITS[read_as]
            others = f" (also plausible: {', '.join(u for u in plausible if u != read_as)})" if len(plausible) > 1 else ""
            warning = (f"units guessed: largest extent {largest:.4g} file units is {_cm(largest)} as metres; "
                       f"read as {read_as} -> {_cm(largest * factor)}{others}; pass --units or --scale to say")
            return factor, read_as, warning
    else:
        raise ValueError(f"units must be one of {UNIT_CHOICES}, got {units!r}")
    size = largest * factor
    if not lo <= size <= hi:
        raise MeshError(path, f"implausible size: largest extent {_cm(size)} with the file read as {read_as} "
                              f"(graspable objects are {_cm(lo)} to {_cm(hi)}); pass --units or --scale")
    return factor, read_as, None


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
    units: str = "m",
    scale: float | None = None,
) -> ProcessedMesh:
    """Repair, scale to metres, recentre at the COM and compute mass/inertia from a density.

    `units` / `scale` say what the file's numbers are (see `choose_scale`); a guessed unit is
    logged as a warning naming the file and kept in `notes`; an implausible size is a MeshError.

    The orientation is kept as given (meshes are expected upright, z up). If the mesh is not
    watertight after repair its volume is meaningless, so the convex hull gives the mass properties.
    """
    check_mesh(mesh, path)
    notes: list[str] = []
    mesh = repair(mesh)
    check_mesh(mesh, path)
    scale, read_as, warning = choose_scale(float(np.max(mesh.extents)), path, units, scale)
    if warning:
        notes.append(warning)
        log.warning("%s: %s", path, warning)
    if scale != 1.0:
        mesh.apply_scale(scale)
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
    return ProcessedMesh(mesh, mass, inertia, used_density, watertight, mass_from, scale, notes,
                         units=read_as, units_guessed=warning is not None, shift=-com)
