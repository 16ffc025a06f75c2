"""Build one object into its cache folder `cache_dir/<name>/`, atomically.

Everything is written into a fresh temporary folder next to the target and published with a
single `os.rename`, so a killed process leaves either no entry or a complete one (never a corrupt
one). `meta.json` holds a fingerprint of the inputs; a mismatch (other seed, density, file,
units, build version) triggers a rebuild.

Resting pose (rest_pose.py): for the sources in `BuildOptions.stable_pose_sources` (folder meshes
by default) the processed mesh is turned into a stable resting pose before anything is written, so
frame O keeps "resting pose = identity rotation", and a Drake drop test checks it (the next
stable pose is tried when it fails). Procedural and YCB objects keep their file orientation (the
grasp data sets are stored in their frames O) and are drop-tested too. The rotation
(`asset.npz` "file_transform", meta "rest_pose") and the drop test (meta "rest_pose.drop_test")
are stored with the object.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import tempfile
import time
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from graspgf_drake.objects.asset import CLOUD_POINTS, ObjectAsset
from graspgf_drake.objects.collision import CoacdOptions, convex_pieces, is_concave
from graspgf_drake.objects.mesh_processing import load_mesh_file, process_mesh
from graspgf_drake.objects.procedural import CONCAVE_CATEGORIES, make_procedural
from graspgf_drake.objects.rest_pose import (MAX_CANDIDATES, RestCandidate, drop_test,
                                             file_pose_tilt, rest_candidates)
from graspgf_drake.objects.sampling import surface_cloud
from graspgf_drake.objects.sdf_writer import object_sdf
from graspgf_drake.objects.support import SUPPORT_RADIUS, support_sphere_centres

log = logging.getLogger(__name__)

BUILD_VERSION = 4  # 4: units option + size check, stable resting pose + drop test
DENSE_POINTS = 8192


@dataclass(frozen=True)
class ObjectSpec:
    """What to build: a procedural instance (category + index + seed) or a mesh file."""

    name: str
    category: str
    source: str  # "procedural" | "ycb" | "folder"
    index: int = -1  # procedural instance index
    path: Path | None = None  # mesh file for "ycb" / "folder"
    units: str = "m"  # what the file's numbers are: "m" | "cm" | "mm" | "auto" (mesh_processing.choose_scale)
    scale: float | None = None  # metres per file unit; overrides `units`


@dataclass(frozen=True)
class BuildOptions:
    """Physical and sampling settings shared by every object of a library."""

    seed: int = 0
    density: float = 400.0
    mass_range: tuple[float, float] = (0.03, 0.5)
    coacd: CoacdOptions = field(default_factory=CoacdOptions)
    stable_pose_sources: tuple[str, ...] = ("folder",)  # turned into a stable rest (others: file pose)
    drop_test: bool = True  # drop every built object on the table in Drake and record how it moved


def fingerprint(spec: ObjectSpec, options: BuildOptions) -> str:
    """Hash of everything the built files depend on."""
    data = {"version": BUILD_VERSION, "spec": {k: str(v) for k, v in asdict(spec).items()},
            "options": asdict(options), "cloud": [CLOUD_POINTS, DENSE_POINTS]}
    if spec.path is not None and spec.path.is_file():
        stat = spec.path.stat()
        data["file"] = [stat.st_size, stat.st_mtime_ns]
    return hashlib.sha1(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def _source_mesh(spec: ObjectSpec, seed: int) -> tuple[trimesh.Trimesh, Path | str, dict]:
    if spec.source == "procedural":
        params, mesh = make_procedural(spec.category, spec.index, seed)
        return mesh, f"<procedural {spec.name}>", params
    if spec.path is None:
        raise ValueError(f"object {spec.name!r} (source {spec.source!r}) has no mesh path")
    return load_mesh_file(spec.path), spec.path, {}


def _write_obj(mesh: trimesh.Trimesh, path: Path) -> None:
    path.write_text(trimesh.exchange.obj.export_obj(mesh, include_normals=False, include_texture=False))


def _transform(R: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T


def _write_entry(folder: Path, spec: ObjectSpec, mesh: trimesh.Trimesh, pieces: list[trimesh.Trimesh],
                 mass: float, inertia: np.ndarray) -> int:
    """visual.obj, collision_*.obj and object.sdf for the mesh as given (frame O); the support count."""
    _write_obj(mesh, folder / "visual.obj")
    uris = []
    for k, piece in enumerate(pieces):
        uri = f"collision_{k:03d}.obj"
        _write_obj(piece, folder / uri)
        uris.append(uri)
    supports = support_sphere_centres(mesh)
    (folder / "object.sdf").write_text(
        object_sdf(spec.name, mass, inertia, "visual.obj", uris, supports, SUPPORT_RADIUS))
    return len(supports)


def _rotated(meshes: list[trimesh.Trimesh], R: np.ndarray) -> list[trimesh.Trimesh]:
    out = []
    for m in meshes:
        m = m.copy()
        m.apply_transform(_transform(R))
        out.append(m)
    return out


def _build_into(folder: Path, spec: ObjectSpec, options: BuildOptions, print_: str) -> None:
    start = time.perf_counter()
    raw, origin, params = _source_mesh(spec, options.seed)
    done = process_mesh(raw, origin, options.density, options.mass_range, units=spec.units, scale=spec.scale)
    mesh = done.mesh
    notes = list(done.notes)
    stable = spec.source in options.stable_pose_sources
    candidates = rest_candidates(mesh) if stable else []
    if not candidates:  # file orientation (procedural / YCB, or no stable face found)
        candidates = [RestCandidate(np.array([0.0, 0.0, -1.0]), float("nan"), "file")]
        if stable:
            notes.append("no stable resting face found: file orientation kept")
    candidates = candidates[:MAX_CANDIDATES]
    # Collision pieces in the file orientation (rotation-invariant: coacd's result is turned with
    # the mesh), computed on the first candidate's orientation when that is not the file's.
    R0 = candidates[0].rotation() if stable else np.eye(3)
    mesh0 = _rotated([mesh], R0)[0]
    concave = spec.category in CONCAVE_CATEGORIES if spec.source == "procedural" else is_concave(mesh0, done.watertight)
    pieces0, method, coacd_s = convex_pieces(mesh0, concave, options.coacd)
    tried: list[dict] = []
    best = None
    for k, cand in enumerate(candidates):
        R = cand.rotation() if stable else np.eye(3)
        dR = R @ R0.T
        posed, pieces = _rotated([mesh0], dR)[0], _rotated(pieces0, dR)
        inertia = R @ done.inertia @ R.T
        inertia = 0.5 * (inertia + inertia.T)
        n_supports = _write_entry(folder, spec, posed, pieces, done.mass, inertia)
        rest_height = -float(posed.bounds[0, 2])
        radius = float(np.linalg.norm(posed.vertices, axis=1).max())
        drop = drop_test(folder / "object.sdf", rest_height, radius) if options.drop_test else None
        entry = {"source": cand.source, "probability": None if np.isnan(cand.probability) else round(cand.probability, 4),
                 "tilt_from_file": round(file_pose_tilt(cand) if stable else 0.0, 4),
                 "drop_test": drop.as_dict() if drop else None}
        tried.append(entry)
        score = 0.0 if drop is None else (0.0 if drop.passed else drop.shift / 5e-3 + drop.tilt / 0.1 + drop.sink / 5e-3)
        if best is None or score < best[0]:
            best = (score, k, R, posed, pieces, inertia, n_supports, rest_height, drop)
        if drop is None or drop.passed or not stable:
            break
    _, k, R, posed, pieces, inertia, n_supports, rest_height, drop = best
    if k != len(tried) - 1:  # the best was not the last written: write it again
        _write_entry(folder, spec, posed, pieces, done.mass, inertia)
    if drop is not None:
        if not drop.passed:
            log.warning("%s: %s", spec.name, drop.line())
        notes.append(drop.line())
    if len(tried) > 1 or candidates[k].source != "file":
        notes.append(f"resting pose: {candidates[k].source} (turned {tried[k]['tilt_from_file']:.3f} rad from "
                     f"the file orientation; {len(tried)} pose(s) drop-tested)")
    file_transform = _transform(R) @ _transform(np.eye(3) * done.scale, done.shift)
    cloud = surface_cloud(posed, CLOUD_POINTS, DENSE_POINTS, seed=[options.seed, zlib.crc32(spec.name.encode())])
    np.savez(folder / "asset.npz", mass=done.mass, com=np.zeros(3), inertia=inertia, cloud=cloud,
             rest_height=rest_height, extents=np.asarray(posed.extents, dtype=np.float64),
             file_transform=file_transform)
    meta = {
        "name": spec.name, "category": spec.category, "source": spec.source, "fingerprint": print_,
        "source_path": str(spec.path) if spec.path else None, "params": params,
        "watertight": done.watertight, "mass_from": done.mass_from, "density": done.density,
        "scale": done.scale, "units": done.units, "units_guessed": done.units_guessed,
        "concave": bool(concave), "collision": method, "n_collision_pieces": len(pieces),
        "n_support_spheres": n_supports,
        "rest_pose": {**tried[k], "rotation_from_file": np.round(R, 9).tolist(), "tried": tried},
        "collision_seconds": round(coacd_s, 3), "build_seconds": round(time.perf_counter() - start, 3),
        "notes": notes,
    }
    (folder / "meta.json").write_text(json.dumps(meta, indent=1))


def read_meta(folder: Path) -> dict | None:
    """The entry's meta.json, or None when absent or unreadable."""
    try:
        return json.loads((folder / "meta.json").read_text())
    except (OSError, ValueError):
        return None


def load_asset(folder: Path) -> ObjectAsset:
    """Read a published cache entry; raises OSError/KeyError/ValueError if it is incomplete."""
    meta = read_meta(folder)
    if meta is None:
        raise ValueError(f"{folder}: missing or unreadable meta.json")
    with np.load(folder / "asset.npz") as data:
        arrays = {k: data[k] for k in data.files}
    for required in ("object.sdf", "visual.obj"):
        if not (folder / required).is_file():
            raise FileNotFoundError(folder / required)
    return ObjectAsset(
        name=meta["name"], category=meta["category"], source=meta["source"],
        mesh_path=folder / "visual.obj", sdf_path=folder / "object.sdf",
        mass=float(arrays["mass"]), com=arrays["com"], inertia=arrays["inertia"],
        cloud=arrays["cloud"].astype(np.float32), rest_height=float(arrays["rest_height"]),
        extents=arrays["extents"], file_transform=arrays.get("file_transform"),
    )


def _publish(tmp: Path, final: Path, print_: str) -> None:
    try:
        os.rename(tmp, final)
        return
    except OSError:
        pass  # the target exists: another process built it, or it is stale
    meta = read_meta(final)
    if meta is not None and meta.get("fingerprint") == print_:
        try:
            load_asset(final)
            return  # a concurrent build won and is complete; keep theirs
        except (OSError, KeyError, ValueError):
            pass  # same inputs but damaged: replace it
    stale = final.with_name(f".stale.{final.name}.{os.getpid()}.{time.monotonic_ns()}")
    os.rename(final, stale)
    os.rename(tmp, final)
    shutil.rmtree(stale, ignore_errors=True)


def build_or_load(spec: ObjectSpec, options: BuildOptions, cache_dir: Path) -> ObjectAsset:
    """The cached asset for `spec`, building (and publishing atomically) when absent or stale."""
    cache_dir.mkdir(parents=True, exist_ok=True)
    final = cache_dir / spec.name
    print_ = fingerprint(spec, options)
    meta = read_meta(final)
    if meta is not None and meta.get("fingerprint") == print_:
        try:
            return load_asset(final)
        except (OSError, KeyError, ValueError) as exc:
            log.warning("cache entry %s unreadable (%s); rebuilding", final, exc)
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp.{spec.name}.", dir=cache_dir))
    try:
        _build_into(tmp, spec, options, print_)
        _publish(tmp, final, print_)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return load_asset(final)
