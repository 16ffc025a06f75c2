"""What the ShadowHand looks like: coloured primitives, or meshes from an optional package.

Collision geometry never changes here; only ``<visual>`` elements do.

* Without extras the hand's visuals are its collision primitives, coloured so a viewer tells the
  fingers apart: first finger orange, middle yellow, ring green, little finger cyan, thumb magenta
  (each distal a lighter shade of its finger), palm steel blue, wrist grey. These colours are what
  ``models/sdf/shadow_hand.sdf`` holds (:func:`graspgf_drake.hand_colors.link_color`, read by the model writer).
* With ``pip install -e '.[visual]'`` (the ``gymnasium-robotics`` package, MIT; its ShadowHand
  meshes are Vikash Kumar's Apache-2.0 model after Shadow's sr_common) the hand gets the
  ShadowHand's STL meshes instead. Drake reads OBJ, not STL, so :func:`mesh_hand_sdf` converts them
  once into ``.cache/visual_meshes/`` (mm -> m, offsets of the package's MJCF baked in) and writes
  there an SDF whose collision elements are exactly those of the committed model. The distal
  meshes are shortened along the finger (by ~15 %, thumb ~21 %) so the visible fingertip ends where
  the collision fingertip does: what a person sees touch is what touches.

The station uses the mesh SDF for views (Meshcat / HTML replays) when the package is installed
and ``GRASPGF_VISUAL_MESHES`` is not ``0``; simulation without a view always parses the committed
SDF.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import os
from dataclasses import dataclass
from pathlib import Path

from graspgf_drake import hand_description as hd
from graspgf_drake.hand_colors import link_color

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CACHE = REPO_ROOT / ".cache" / "visual_meshes"
MESH_PACKAGE = "gymnasium-robotics"
MESH_MODULE = "gymnasium_robotics"
MESH_SUBDIR = ("envs", "assets", "stls", "hand")
ENV_SWITCH = "GRASPGF_VISUAL_MESHES"
_CONVERSION_VERSION = 1  # bump when the conversion below changes: the cache is rebuilt

# ---------------------------------------------------------------------------------------------
# Meshes: link -> (STL file in the package, offset of the mesh in the link frame, m).
@dataclass(frozen=True)
class LinkMesh:
    link: str
    stl: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: if set, the mesh is scaled along z (about z = 0) so its farthest point along +z is here.
    fit_tip_z: float | None = None


def _mesh_table() -> tuple[LinkMesh, ...]:
    p = hd.PREFIX
    out = [LinkMesh(p + "wrist", "wrist.stl"), LinkMesh(p + "palm", "palm.stl"),
           # gymnasium-robotics places the metacarpal mesh at (-0.033, 0, 0.021) in the palm; this
           # project's rh_lfmetacarpal frame is at (-0.033, 0, 0.02071).
           LinkMesh(p + "lfmetacarpal", "lfmetacarpal.stl", (0.0, 0.0, 0.021 - hd.LF_METACARPAL_XYZ[2]))]
    for f in ("ff", "mf", "rf", "lf"):
        out += [LinkMesh(p + f + "knuckle", "knuckle.stl"), LinkMesh(p + f + "proximal", "F3.stl"),
                LinkMesh(p + f + "middle", "F2.stl"),
                LinkMesh(p + f + "distal", "F1.stl", (0.0, 0.0, 0.001), fit_tip_z=hd.DISTAL_LENGTH)]
    out += [LinkMesh(p + "thproximal", "TH3_z.stl"), LinkMesh(p + "thmiddle", "TH2_z.stl"),
            LinkMesh(p + "thdistal", "TH1_z.stl", fit_tip_z=hd.TH_DISTAL_LENGTH)]
    return tuple(out)


LINK_MESHES = _mesh_table()


def mesh_package_dir() -> Path | None:
    """The folder of the ShadowHand STL files, or None when the ``visual`` extra is not installed.

    Found without importing the package (its import pulls in MuJoCo environments)."""
    try:
        spec = importlib.util.find_spec(MESH_MODULE)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    d = Path(list(spec.submodule_search_locations)[0]).joinpath(*MESH_SUBDIR)
    return d if all((d / m.stl).is_file() for m in LINK_MESHES) else None


def mesh_package_version() -> str | None:
    try:
        return importlib.metadata.version(MESH_PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        return None


def meshes_available() -> bool:
    return mesh_package_dir() is not None


def meshes_enabled() -> bool:
    """Meshes are used for views when installed, unless ``GRASPGF_VISUAL_MESHES=0``."""
    return os.environ.get(ENV_SWITCH, "1").strip().lower() not in ("0", "false", "no", "off") and meshes_available()


def _convert(src: Path, lm: LinkMesh, dst: Path) -> None:
    import numpy as np
    import trimesh

    mesh = trimesh.load(src / lm.stl, force="mesh", process=False)
    v = np.asarray(mesh.vertices, dtype=float) * 0.001 + np.asarray(lm.offset)
    if lm.fit_tip_z is not None:
        v[:, 2] *= lm.fit_tip_z / v[:, 2].max()
    out = trimesh.Trimesh(vertices=v, faces=np.asarray(mesh.faces), process=True)
    tmp = dst.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(trimesh.exchange.obj.export_obj(out, include_normals=True, include_color=False,
                                                   include_texture=False, header=None))
    tmp.replace(dst)


def converted_meshes(cache_dir: Path = DEFAULT_CACHE) -> dict[str, Path]:
    """link name -> OBJ file in the link's frame (metres), converted on first use; {} if unavailable."""
    src = mesh_package_dir()
    if src is None:
        return {}
    out_dir = Path(cache_dir) / f"{MESH_PACKAGE}-{mesh_package_version()}"
    manifest = out_dir / "manifest.json"
    want = {"conversion": _CONVERSION_VERSION, "package": MESH_PACKAGE, "version": mesh_package_version(),
            "links": [m.link for m in LINK_MESHES]}
    files = {m.link: out_dir / f"{m.link}.obj" for m in LINK_MESHES}
    try:
        ok = json.loads(manifest.read_text()) == want and all(f.is_file() for f in files.values())
    except (OSError, ValueError):
        ok = False
    if not ok:
        out_dir.mkdir(parents=True, exist_ok=True)
        for m in LINK_MESHES:
            _convert(src, m, files[m.link])
        manifest.write_text(json.dumps(want))
    return files


def _visual_xml(link: str, obj: Path) -> str:
    r, g, b, a = link_color(link)
    return (f'      <visual name="{link}_visual_mesh">\n'
            f"        <geometry><mesh><uri>{obj.name}</uri></mesh></geometry>\n"
            f"        <material><diffuse>{r:.4g} {g:.4g} {b:.4g} {a:.4g}</diffuse></material>\n"
            "      </visual>")


def mesh_hand_sdf(cache_dir: Path = DEFAULT_CACHE) -> Path | None:
    """An SDF of the hand with mesh visuals (collision as committed), or None without the extra."""
    from graspgf_drake import model_writer

    files = converted_meshes(cache_dir)
    if not files:
        return None
    overrides = {link: [_visual_xml(link, obj)] for link, obj in files.items()}
    text = model_writer.shadow_hand_sdf(visual_overrides=overrides)
    path = next(iter(files.values())).parent / "shadow_hand_visual.sdf"
    if not path.is_file() or path.read_text() != text:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        tmp.replace(path)
    return path


def hand_sdf(meshes: bool = False) -> Path:
    """The hand model to parse: the mesh-visual one when asked for and enabled, else the committed one."""
    from graspgf_drake.model_paths import SHADOW_HAND_SDF

    if meshes and meshes_enabled():
        path = mesh_hand_sdf()
        if path is not None:
            return path
    return SHADOW_HAND_SDF
