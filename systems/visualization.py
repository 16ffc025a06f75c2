"""Meshcat views of the station: what is drawn, where the camera looks, replays and screenshots.

    view = MeshcatView.create(contact_forces="hand_object")   # a localhost Meshcat + options
    episode = GraspEpisode(scenario, obj, policy=policy, meshcat=view)   # any `meshcat=` argument
    frame_grasp(view, spec.object_pose, spec.trajectory)      # camera on the hand and the object
    view.StartRecording(); ...; view.StopRecording(); view.PublishRecording()
    Path("out/replay.html").write_text(view.static_html())    # the camera and view settings kept
    screenshot("out/replay.html", "out/replay.png")           # headless Chromium, if installed

:func:`add_visualization` (called by ``build_station`` when it gets a Meshcat) draws the
illustration geometry (and the hidden proximity layer) like Drake's ``AddDefaultVisualization``,
but no contact forces unless the view asks: Drake's contact visualiser draws every contact,
the hand's own links and the table included, at 10 N per metre, which ran off the screen.
:class:`ContactForceArrows` draws only hand-object contacts (``"all"`` for every contact), as arrows
that end at the contact point, |f| / ``newtons_per_meter`` long (2 cm per N by default) and never
longer than ``max_arrow_length`` (6 cm).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import Cylinder, Meshcat, MeshcatParams, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import LeafSystem

CONTACT_FORCE_MODES = ("off", "hand_object", "all")


@dataclass
class MeshcatView:
    """A Meshcat and how to draw the station on it; passes for a Meshcat (attribute access falls
    through), so it goes wherever a ``meshcat=`` argument does."""

    meshcat: Meshcat
    contact_forces: str = "off"  # one of CONTACT_FORCE_MODES
    newtons_per_meter: float = 50.0  # arrow length: 1 N -> 2 cm
    max_arrow_length: float = 0.06
    force_threshold: float = 0.05  # N; smaller contact forces are not drawn
    show_axes: bool = False
    show_grid: bool = False
    camera: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)  # (position, target)

    def __post_init__(self):
        if self.contact_forces not in CONTACT_FORCE_MODES:
            raise ValueError(f"contact_forces must be one of {CONTACT_FORCE_MODES}, got {self.contact_forces!r}")
        self.meshcat.SetProperty("/Axes", "visible", self.show_axes)
        self.meshcat.SetProperty("/Grid", "visible", self.show_grid)

    @classmethod
    def create(cls, **options) -> "MeshcatView":
        """A Meshcat served on localhost only (never all interfaces)."""
        return cls(Meshcat(MeshcatParams(host="localhost")), **options)

    def __getattr__(self, name):  # only called for names the dataclass lacks
        if name == "meshcat":
            raise AttributeError(name)
        return getattr(self.meshcat, name)

    def SetCameraPose(self, camera_in_world, target_in_world) -> None:
        self.camera = (np.asarray(camera_in_world, float).copy(), np.asarray(target_in_world, float).copy())
        self.meshcat.SetCameraPose(self.camera[0], self.camera[1])

    def static_html(self) -> str:
        """``Meshcat.StaticHtml()`` with this view's camera, axes and grid (StaticHtml keeps neither)."""
        return inject_view_settings(self.meshcat.StaticHtml(), camera=self.camera, show_axes=self.show_axes,
                                    show_grid=self.show_grid)


def _meshcat_of(m) -> Meshcat:
    return m.meshcat if isinstance(m, MeshcatView) else m


def _three(p) -> list[float]:
    """Drake's z-up world -> three.js' y-up world (what meshcat's camera properties use)."""
    x, y, z = (float(v) for v in p)
    return [x, z, -y]


def inject_view_settings(html: str, camera=None, show_axes: bool = False, show_grid: bool = False) -> str:
    """Add camera pose and axes/grid visibility to a Meshcat static HTML page.

    Meshcat's static page starts with a fixed camera ([0, 1, 3] in three.js' frame, i.e. 3 m down
    the -y axis looking at the origin) and replays the scene tree, not the camera; so the settings
    are appended as viewer calls after that default view."""
    lines = [f'viewer.set_property(["Axes"], "visible", {str(bool(show_axes)).lower()});',
             f'viewer.set_property(["Grid"], "visible", {str(bool(show_grid)).lower()});']
    if camera is not None:
        pos, target = camera
        lines += ['viewer.set_transform(["Cameras", "default"], [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]);',
                  f'viewer.set_property(["Cameras", "default", "rotated", "<object>"], "position", {_three(pos)});',
                  f"viewer.set_camera_target({_three(target)});"]
    snippet = "\n    ".join(["// graspgf_drake view settings"] + lines) + "\n"
    anchor = "// With meshcat's upgrade of three.js"
    if anchor in html:
        return html.replace(anchor, snippet + "    " + anchor, 1)
    end = html.rfind("</script>")
    if end < 0:
        raise ValueError("not a Meshcat static HTML page (no <script>)")
    return html[:end] + snippet + html[end:]


def frame_grasp(view, object_pose, wrist_poses=None, lift_height: float = 0.2, fov_deg: float = 75.0,
                margin: float = 1.1, avoid=None):
    """Point the camera at the object and the hand's grasp (the last wrist pose), from the side
    that shows the thumb and the fingers, with the lift above the object in view too.

    ``avoid``: a point (e.g. the UR10e's base) the camera keeps away from, so the arm does not
    stand between the camera and the hand. Returns (camera position, target)."""
    from graspgf_drake.poses import vector_to_pose

    p_obj = np.asarray(object_pose, float)[:3]
    pts = [p_obj, p_obj + [0.0, 0.0, lift_height]]
    side = np.array([1.0, -1.0, 0.0])
    if wrist_poses is not None and len(wrist_poses):
        X = vector_to_pose(np.asarray(wrist_poses[-1], float))
        R = X.rotation().matrix()
        up = np.array([0, 0, lift_height])
        for p in (X.translation() - 0.03 * R[:, 2], X.translation() + 0.18 * R[:, 2]):  # wrist .. fingertips
            pts += [p, p + up]
        # Look across the palm from the thumb side: the thumb (+x_wrist) and the fingers' pads
        # (-y_wrist) face the camera.
        side = R[:, 0] - 0.5 * R[:, 1]
    pts = np.array(pts)
    target = 0.5 * (pts.min(0) + pts.max(0))
    radius = max(0.12, 0.5 * float(np.linalg.norm(pts.max(0) - pts.min(0))))
    side = np.array([side[0], side[1], 0.0])
    if np.linalg.norm(side) < 1e-6:
        side = np.array([1.0, -1.0, 0.0])
    side /= np.linalg.norm(side)
    if avoid is not None:  # the azimuth nearest the preferred side that looks away from `avoid`
        away = np.asarray(avoid, float)[:3] - target
        away = np.array([away[0], away[1], 0.0]) / max(np.linalg.norm(away[:2]), 1e-9)
        cands = [np.array([np.cos(a), np.sin(a), 0.0]) for a in np.radians(np.arange(0, 360, 15))]
        side = max(cands, key=lambda c: float(c @ side) - 3.0 * max(0.0, float(c @ away) + 0.3))
    d = side * np.cos(np.radians(30)) + np.array([0, 0, np.sin(np.radians(30))])
    dist = margin * radius / np.sin(np.radians(fov_deg) / 2)
    pos = target + dist * d
    pos[2] = max(pos[2], 0.05)  # never below the table top
    view.SetCameraPose(pos, target)
    return pos, target


class ContactForceArrows(LeafSystem):
    """Draws contact forces as arrows on Meshcat (and into a recording), filtered and bounded.

    ``mode="hand_object"`` draws the force each hand-object contact puts on the object, as an arrow
    whose head is at the contact point; ``"all"`` draws every contact (force on body B). Length:
    |f| / newtons_per_meter, at most max_arrow_length. Arrows are a pool of Meshcat paths under
    ``prefix`` shown or hidden each publish, so a recorded replay shows them at their times.
    """

    def __init__(self, meshcat: Meshcat, plant, scene_graph, mode: str = "hand_object", hand=None, obj=None,
                 period: float = 1 / 32, newtons_per_meter: float = 50.0, max_arrow_length: float = 0.06,
                 force_threshold: float = 0.05, radius: float = 0.0018, prefix: str = "contact_forces",
                 color=Rgba(0.9, 0.1, 0.1, 1.0)):
        super().__init__()
        if mode not in ("hand_object", "all"):
            raise ValueError(f"mode must be 'hand_object' or 'all', got {mode!r}")
        self._meshcat, self._mode, self._plant = meshcat, mode, plant
        self._inspector = scene_graph.model_inspector()
        self._hand = {int(i) for i in plant.GetBodyIndices(hand)} if hand is not None else set()
        self._obj = {int(i) for i in plant.GetBodyIndices(obj)} if obj is not None else set()
        self._npm, self._max, self._threshold = float(newtons_per_meter), float(max_arrow_length), float(force_threshold)
        self._radius, self._prefix, self._color = radius, "/" + prefix.strip("/"), color
        self._n_created = 0
        self._n_shown = 0
        self.DeclareAbstractInputPort("contact_results", Value(ContactResults()))
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclareInitializationPublishEvent(self._initialise)

    # --- which contacts, which force ---------------------------------------------------------
    def _body_of_geometry(self, geometry_id) -> int:
        return int(self._plant.GetBodyFromFrameId(self._inspector.GetFrameId(geometry_id)).index())

    def _force_on_shown_body(self, a: int, b: int, f_on_b: np.ndarray):
        """The force to draw, or None when this pair is filtered out."""
        if self._mode == "all":
            return f_on_b
        if a in self._hand and b in self._obj:
            return f_on_b
        if b in self._hand and a in self._obj:
            return -f_on_b
        return None

    def arrows(self, contact_results: ContactResults) -> list[tuple[np.ndarray, np.ndarray]]:
        """(contact point, force) of every contact to draw, forces in N, world frame."""
        out = []
        for i in range(contact_results.num_point_pair_contacts()):
            info = contact_results.point_pair_contact_info(i)
            f = self._force_on_shown_body(int(info.bodyA_index()), int(info.bodyB_index()), np.asarray(info.contact_force()))
            if f is not None:
                out.append((np.asarray(info.contact_point()), f))
        for i in range(contact_results.num_hydroelastic_contacts()):
            info = contact_results.hydroelastic_contact_info(i)
            s = info.contact_surface()
            a, b = self._body_of_geometry(s.id_M()), self._body_of_geometry(s.id_N())
            # F_Ac_W is the force on the body of id_M at the centroid; the force on N is its negation.
            f = self._force_on_shown_body(a, b, -np.asarray(info.F_Ac_W().translational()))
            if f is not None:
                out.append((np.asarray(s.centroid()), f))
        return [(p, f) for p, f in out if np.linalg.norm(f) >= self._threshold]

    def arrow_length(self, force_norm: float) -> float:
        return min(force_norm / self._npm, self._max)

    # --- drawing -------------------------------------------------------------------------------
    def _path(self, k: int) -> str:
        return f"{self._prefix}/{k}"

    def _create(self, k: int, t: float) -> None:
        m, path = self._meshcat, self._path(k)
        m.SetObject(path + "/shaft/cylinder", Cylinder(self._radius, 1.0), self._color)
        m.SetTransform(path + "/shaft/cylinder", RigidTransform([0, 0, 0.5]))
        m.SetObject(path + "/head", Sphere(2.2 * self._radius), self._color)
        m.SetProperty(path, "visible", False)
        if t > 0:  # a replay must not show it before now
            m.SetProperty(path, "visible", False, 0.0)

    def _initialise(self, context):
        self._meshcat.Delete(self._prefix)
        self._n_created = self._n_shown = 0

    def _publish(self, context):
        t = context.get_time()
        arrows = self.arrows(self.get_input_port(0).Eval(context))
        m = self._meshcat
        for k, (p, f) in enumerate(arrows):
            if k >= self._n_created:
                self._create(k, t)
                self._n_created += 1
            norm = float(np.linalg.norm(f))
            u = f / norm
            length = self.arrow_length(norm)
            X = RigidTransform(RotationMatrix.MakeFromOneVector(u, 2), p - length * u)
            path = self._path(k)
            m.SetTransform(path, X, t)
            m.SetProperty(path + "/shaft", "scale", [1.0, 1.0, length], t)
            m.SetTransform(path + "/head", RigidTransform([0, 0, length]), t)
            m.SetProperty(path, "visible", True, t)
        for k in range(len(arrows), self._n_shown):
            m.SetProperty(self._path(k), "visible", False, t)
        self._n_shown = len(arrows)


def add_visualization(builder, plant, scene_graph, meshcat, hand=None, obj=None):
    """Illustration (and hidden proximity) geometry on ``meshcat``; contact arrows if the view asks.

    ``meshcat``: a Meshcat (no contact forces) or a :class:`MeshcatView`. Returns the arrows system
    or None."""
    from pydrake.visualization import ApplyVisualizationConfig, VisualizationConfig

    view = meshcat if isinstance(meshcat, MeshcatView) else None
    m = _meshcat_of(meshcat)
    ApplyVisualizationConfig(VisualizationConfig(publish_contacts=False, publish_inertia=False), builder,
                             plant=plant, scene_graph=scene_graph, meshcat=m)
    if view is None or view.contact_forces == "off":
        return None
    arrows = builder.AddNamedSystem("contact_force_arrows", ContactForceArrows(
        m, plant, scene_graph, mode=view.contact_forces, hand=hand, obj=obj,
        newtons_per_meter=view.newtons_per_meter, max_arrow_length=view.max_arrow_length,
        force_threshold=view.force_threshold))
    builder.Connect(plant.get_contact_results_output_port(), arrows.get_input_port())
    return arrows


# ---------------------------------------------------------------------------------------------
# Headless screenshots (Debian's chromium).
def find_chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(html: Path, png: Path, size=(800, 600), time_ms: int = 4000, timeout_s: float = 60.0,
               attempts: int = 3) -> Path:
    """Render ``html`` in headless Chromium and save a PNG, ``time_ms`` of wall time after the page
    starts loading (a replay plays meanwhile: past its end it shows the last frame; on a loaded
    machine it may be mid-play). Raises RuntimeError without Chromium or when no try wrote a PNG.

    Why wall time and tries: Chromium's ``--virtual-time-budget`` with software WebGL hung in about
    one start in three here (Chromium 156, Debian; measured 3 of 8 and 4 of 5 with ``--headless=new``),
    while ``--timeout`` returned in 2-4 s every time (9 of 9, 4 of them with both cores busy). A try
    that still hangs is killed after ``timeout_s`` and started again with a fresh profile."""
    exe = find_chromium()
    if exe is None:
        raise RuntimeError("no Chromium found (apt-get install chromium)")
    html, png = Path(html).resolve(), Path(png).resolve()
    if not html.is_file():
        raise FileNotFoundError(f"no HTML replay at {html}")
    png.parent.mkdir(parents=True, exist_ok=True)
    png.unlink(missing_ok=True)
    errors = []
    for attempt in range(max(1, attempts)):
        with tempfile.TemporaryDirectory(prefix="graspgf-chromium-") as profile:
            cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                   "--disable-background-networking", "--disable-component-update", "--disable-sync",
                   "--hide-scrollbars", f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
                   f"--timeout={int(time_ms)}", f"--screenshot={png}", html.as_uri()]
            try:
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
            except subprocess.TimeoutExpired:
                errors.append(f"try {attempt + 1}: no answer in {timeout_s:.0f} s")
                continue
        if png.is_file() and png.stat().st_size > 0:
            return png
        errors.append(f"try {attempt + 1}: exit {proc.returncode}: {proc.stderr[-800:]}")
    raise RuntimeError("chromium wrote no screenshot of " + str(html) + ":\n" + "\n".join(errors))


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="Screenshot a Meshcat HTML replay in headless Chromium, e.g.\n"
                                 "  python -m systems.simulate --html out/grasp.html\n"
                                 "  python -m systems.visualization out/grasp.html out/grasp.png",
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("html", type=Path)
    ap.add_argument("png", type=Path)
    ap.add_argument("--size", type=int, nargs=2, default=(800, 600), metavar=("W", "H"))
    ap.add_argument("--time-ms", type=int, default=4000,
                    help="wall time after the page starts loading, ms (the replay plays meanwhile; past its end: the last frame; default 4000)")
    ap.add_argument("--colours", type=int, default=0, help="quantise to this many colours (a small PNG); 0: off")
    args = ap.parse_args(argv)
    png = screenshot(args.html, args.png, size=tuple(args.size), time_ms=args.time_ms)
    if args.colours:
        from PIL import Image
        Image.open(png).convert("RGB").quantize(args.colours).save(png, optimize=True)
    print(f"wrote {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
