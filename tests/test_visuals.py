"""What the hand looks like: primitive colours, and (with the `visual` extra) meshes that line up with the links."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from graspgf_drake import hand_description as hd
from graspgf_drake import hand_colors, model_writer, visuals

needs_meshes = pytest.mark.skipif(not visuals.meshes_available(),
                                  reason="the `visual` extra (gymnasium-robotics) is not installed: "
                                         "pip install -e '.[visual]'")


def _links(sdf_text: str):
    return {link.get("name"): link for link in ET.fromstring(sdf_text).iter("link")}


def _diffuse(link_el):
    return [tuple(float(x) for x in v.find("material/diffuse").text.split()) for v in link_el.iter("visual")]


def test_primitive_colours_tell_fingers_thumb_and_palm_apart():
    links = _links(model_writer.SHADOW_HAND_SDF.read_text())
    for name, el in links.items():
        for rgba in _diffuse(el):
            assert rgba == pytest.approx(hand_colors.link_color(name), abs=1e-6), name
            assert 0.2126 * rgba[0] + 0.7152 * rgba[1] + 0.0722 * rgba[2] > 0.3, f"{name} is nearly black"
    # Each finger's proximal (the part a viewer sees) differs from every other finger's, the thumb's and the palm's.
    groups = {f: hand_colors.link_color(f"rh_{f}proximal") for f in ("ff", "mf", "rf", "lf", "th")}
    groups["palm"] = hand_colors.link_color("rh_palm")
    cols = np.array([c[:3] for c in groups.values()])
    dists = np.linalg.norm(cols[:, None] - cols[None], axis=-1)[np.triu_indices(len(cols), 1)]
    assert dists.min() > 0.2, dict(zip(groups, cols.round(2).tolist()))
    # A finger's links share its colour family: distal lighter than proximal, same hue order.
    for f in ("ff", "mf", "rf", "lf", "th"):
        assert sum(hand_colors.link_color(f"rh_{f}distal")[:3]) > sum(hand_colors.link_color(f"rh_{f}proximal")[:3])


def test_hand_sdf_falls_back_to_primitives(monkeypatch):
    assert visuals.hand_sdf(meshes=False) == model_writer.SHADOW_HAND_SDF
    monkeypatch.setenv(visuals.ENV_SWITCH, "0")
    assert visuals.hand_sdf(meshes=True) == model_writer.SHADOW_HAND_SDF
    monkeypatch.delenv(visuals.ENV_SWITCH)
    monkeypatch.setattr(visuals, "mesh_package_dir", lambda: None)
    assert visuals.hand_sdf(meshes=True) == model_writer.SHADOW_HAND_SDF
    assert visuals.mesh_hand_sdf() is None


@pytest.fixture(scope="module")
def mesh_sdf(tmp_path_factory):
    return visuals.mesh_hand_sdf(tmp_path_factory.mktemp("visual_meshes"))


def _without_visuals(sdf_text: str) -> str:
    root = ET.fromstring(sdf_text)
    for link in root.iter("link"):
        for v in link.findall("visual"):
            link.remove(v)
    for el in root.iter():
        el.text = (el.text or "").strip()
        el.tail = ""
    return ET.tostring(root, encoding="unicode")


@needs_meshes
def test_mesh_sdf_changes_visuals_only(mesh_sdf):
    text = mesh_sdf.read_text()
    assert _without_visuals(text) == _without_visuals(model_writer.SHADOW_HAND_SDF.read_text())
    links = _links(text)
    for m in visuals.LINK_MESHES:
        uris = [u.text for u in links[m.link].iter("uri")]
        assert uris == [f"{m.link}.obj"] and (mesh_sdf.parent / uris[0]).is_file()
        assert not links[m.link].findall("visual/geometry/capsule") + links[m.link].findall("visual/geometry/box")


def _flexed_plant(sdf):
    from pydrake.geometry import Role, SceneGraph
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.framework import DiagramBuilder

    b = DiagramBuilder()
    plant = b.AddSystem(MultibodyPlant(0.0))
    sg = b.AddSystem(SceneGraph())
    plant.RegisterAsSourceForSceneGraph(sg)
    b.Connect(plant.get_geometry_pose_output_port(), sg.get_source_pose_port(plant.get_source_id()))
    Parser(plant).AddModels(str(sdf))
    plant.Finalize()
    d = b.Build()
    ctx = d.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    rng = np.random.default_rng(0)
    for name in hd.FINGER_JOINTS:  # somewhere inside the limits, not the zero pose
        j = plant.GetJointByName(name)
        j.set_angle(pc, rng.uniform(j.position_lower_limits()[0], j.position_upper_limits()[0]))
    qo = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx))
    return plant, sg, qo, Role


@needs_meshes
def test_mesh_fingertips_line_up_with_collision_tips(mesh_sdf):
    """In a flexed pose, each distal mesh's farthest point along its finger is within 2 mm of the
    collision fingertip (the capsule's end), and the mesh stays on the link's axis."""
    import trimesh

    plant, sg, qo, Role = _flexed_plant(mesh_sdf)
    insp = sg.model_inspector()
    for body_name, length in zip(hd.FINGERTIP_BODIES, hd.FINGERTIP_LENGTHS):
        frame = plant.GetBodyFrameIdOrThrow(plant.GetBodyByName(body_name).index())
        (gv,) = insp.GetGeometries(frame, Role.kIllustration)
        (gc,) = insp.GetGeometries(frame, Role.kProximity)
        X_WG, X_WC = qo.GetPoseInWorld(gv), qo.GetPoseInWorld(gc)
        v = np.asarray(trimesh.load(mesh_sdf.parent / f"{body_name}.obj", force="mesh", process=False).vertices)
        # The mesh's tip: the centre of its vertices within 1 mm of its farthest point along z.
        p_tip_mesh = X_WG @ v[v[:, 2] > v[:, 2].max() - 0.001].mean(0)
        cap = insp.GetShape(gc)
        p_tip_collision = X_WC @ np.array([0, 0, cap.length() / 2 + cap.radius()])
        assert np.linalg.norm(p_tip_mesh - p_tip_collision) < 0.002, body_name
        # The collision tip is the link's tip: `length` along the body's z.
        assert np.linalg.norm(X_WG.inverse() @ p_tip_collision - [0, 0, length]) < 1e-6
        # On the axis: the mesh's cross-section centre is within 2 mm of the body's z axis.
        centre = 0.5 * (v[:, :2].min(0) + v[:, :2].max(0))
        assert np.linalg.norm(centre) < 0.002, (body_name, centre)


@needs_meshes
def test_every_mesh_overlaps_its_collision_geometry(mesh_sdf):
    """Frames, units (mm -> m) and offsets: each mesh's box centre is within 1.5 cm of its link's
    collision geometry centre, and the mesh is about as long (along z) as the link."""
    import trimesh

    for m in visuals.LINK_MESHES:
        link = hd.LINK_BY_NAME[m.link]
        v = np.asarray(trimesh.load(mesh_sdf.parent / f"{m.link}.obj", force="mesh", process=False).vertices)
        lo, hi = v.min(0), v.max(0)
        assert 0.005 < hi[2] - lo[2] < 0.13, (m.link, lo, hi)  # metres, not millimetres
        if not link.geometry or m.link.endswith("wrist"):  # knuckles have no collision; the wrist's is the flange
            continue
        g = link.geometry[0]
        assert np.linalg.norm(0.5 * (lo + hi) - np.asarray(g.center)) < 0.015, (m.link, 0.5 * (lo + hi), g.center)
