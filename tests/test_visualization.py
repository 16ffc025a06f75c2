"""Views: no contact arrows unless asked, hand-object arrows only, bounded; the camera; a headless screenshot."""

import numpy as np
import pytest
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import Simulator

from graspgf_drake import hand_description as hd
from graspgf_drake.poses import pose_to_vector
from graspgf_drake.scenario import Scenario
from systems.station import build_station
from pydrake.math import RigidTransform
from systems import visualization as vis


@pytest.fixture(scope="module")
def cylinder(object_cache):
    from graspgf_drake.objects import ObjectLibrary
    return ObjectLibrary(cache_dir=object_cache).get("cylinder_002")


@pytest.fixture(scope="module")
def view():
    return vis.MeshcatView.create()


# Fingers along +x, palm facing down (-y_wrist = -z world): the palm box's centre is 0.08 m along the fingers.
_R_PALM_DOWN = RotationMatrix(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))


def _palm_on_object_pose(obj, depth=0.002):
    top = 2 * obj.rest_height
    return pose_to_vector(RigidTransform(_R_PALM_DOWN, [-0.08, 0.0, top + 0.013 - depth]))


def _system_names(diagram):
    names = []
    for s in diagram.GetSystems():
        names.append(s.get_name())
        if hasattr(s, "GetSystems"):
            names += _system_names(s)
    return names


def test_view_passes_for_a_meshcat(view):
    assert view.web_url().startswith("http://localhost:")  # falls through to the Meshcat
    with pytest.raises(ValueError):
        vis.MeshcatView(view.meshcat, contact_forces="some")


def test_no_contact_forces_by_default(view, cylinder):
    for m in (view.meshcat, view):  # a plain Meshcat and a default view
        names = _system_names(build_station(Scenario(), cylinder, meshcat=m).diagram)
        assert "contact_force_arrows" not in names
        assert not any("contact" in n.lower() and "visualizer" in n.lower() for n in names), names
        assert any("meshcat_visualizer" in n for n in names), names


def _contacts(cylinder, mode, wrist_pose):
    v = vis.MeshcatView.create(contact_forces=mode)
    st = build_station(Scenario(), cylinder, meshcat=v)
    arrows = next(s for s in st.diagram.GetSystems() if s.get_name() == "contact_force_arrows")
    ctx = st.diagram.CreateDefaultContext()
    st.set_wrist(ctx, wrist_pose)
    st.set_fingers(ctx, hd.open_hand())
    st.set_object(ctx, np.array([0, 0, cylinder.rest_height - 0.001, 1, 0, 0, 0]))  # 1 mm into the table
    for name, value in (("wrist_pose_desired", wrist_pose), ("finger_targets", hd.open_hand())):
        st.diagram.GetInputPort(name).FixValue(ctx, value)
    Simulator(st.diagram, ctx).AdvanceTo(0.002)  # the plant's outputs are sampled at its steps
    cr = st.diagram.GetOutputPort("contact_results").Eval(ctx)
    return arrows, arrows.arrows(cr)


def test_contact_arrows_hand_object_only_and_bounded(cylinder):
    far = np.array([0.3, 0.3, 0.4, 1, 0, 0, 0.0])
    arrows, shown = _contacts(cylinder, "hand_object", far)
    assert shown == []  # the object on the table is not a hand-object contact
    _, shown = _contacts(cylinder, "all", far)
    assert len(shown) >= 1 and all(f[2] > 0 for _, f in shown)  # the table holds the object up
    arrows, shown = _contacts(cylinder, "hand_object", _palm_on_object_pose(cylinder))
    assert len(shown) >= 1
    for p, f in shown:  # force of the palm on the object: down, at the object's top
        assert f[2] < 0 and p[2] == pytest.approx(2 * cylinder.rest_height, abs=0.004)
    assert arrows.arrow_length(1e4) == pytest.approx(0.06)  # never off the screen
    assert arrows.arrow_length(0.5) == pytest.approx(0.01)


def test_frame_grasp_looks_at_hand_and_object():
    v = vis.MeshcatView.create()
    obj = np.array([0.05, -0.02, 0.04, 1, 0, 0, 0])
    grasp = _palm_on_object_pose(type("O", (), {"rest_height": 0.04})())
    pos, target = vis.frame_grasp(v, obj, [grasp])
    assert pos[2] > 0.1  # above the table, never inside it
    assert np.linalg.norm(target[:2] - obj[:2]) < 0.15 and 0.0 < target[2] < 0.4
    assert 0.2 < np.linalg.norm(pos - target) < 1.0
    html = v.static_html()
    assert "set_camera_target" in html and '"Axes"], "visible", false' in html
    base = np.array([0.0, -0.75, 0.0])  # the UR10e's: the camera looks from the other side
    pos, target = vis.frame_grasp(v, obj, [grasp], avoid=base)
    assert (pos - target)[:2] @ (base - target)[:2] < 0


def _replay(cylinder, tmp_path, seconds=0.4):
    """A short recorded replay: the hand over the object, fingers closing."""
    v = vis.MeshcatView.create(contact_forces="hand_object")
    st = build_station(Scenario(), cylinder, meshcat=v)
    sim = Simulator(st.diagram)
    ctx = sim.get_mutable_context()
    pose = _palm_on_object_pose(cylinder, depth=-0.01)
    st.set_wrist(ctx, pose)
    st.set_fingers(ctx, hd.open_hand())
    st.set_object(ctx, np.array([0, 0, cylinder.rest_height, 1, 0, 0, 0]))
    st.diagram.GetInputPort("wrist_pose_desired").FixValue(ctx, pose)
    st.diagram.GetInputPort("finger_targets").FixValue(ctx, np.clip(hd.open_hand() + 0.6, hd.ACTUATED_LOWER,
                                                                     hd.ACTUATED_UPPER))
    vis.frame_grasp(v, np.array([0, 0, cylinder.rest_height, 1, 0, 0, 0]), [pose], lift_height=0.0)
    v.StartRecording()
    sim.Initialize()
    sim.AdvanceTo(seconds)
    v.StopRecording()
    v.PublishRecording()
    html = tmp_path / "replay.html"
    html.write_text(v.static_html())
    return html


def test_replay_screenshot_is_not_blank(cylinder, tmp_path):
    if vis.find_chromium() is None:
        pytest.skip("no Chromium for a headless screenshot (apt-get install chromium)")
    from PIL import Image

    html = _replay(cylinder, tmp_path)
    for time_ms in (1500, 6000):  # wall time: with the cores busy, 1.5 s may not load the scene (a CI failure)
        png = vis.screenshot(html, tmp_path / "replay.png", size=(480, 360), time_ms=time_ms)
        img = np.asarray(Image.open(png).convert("RGB"), dtype=float)
        if _hand_colours_on_screen(img):
            break
    assert img.shape == (360, 480, 3)
    assert img.std() > 15.0  # not one flat colour
    colours = {tuple(c) for c in (img[::4, ::4] // 32).reshape(-1, 3).astype(int)}
    assert len(colours) >= 8, len(colours)
    assert _hand_colours_on_screen(img)


def _hand_colours_on_screen(img: np.ndarray) -> bool:
    """Some strongly saturated pixels (the fingers' colours), not just grey and beige."""
    return bool(((img.max(-1) - img.min(-1)) > 120).mean() > 0.002)


def test_screenshot_names_a_missing_replay(tmp_path):
    if vis.find_chromium() is None:
        pytest.skip("no Chromium")
    with pytest.raises(FileNotFoundError, match="no HTML replay"):
        vis.screenshot(tmp_path / "missing.html", tmp_path / "x.png")
