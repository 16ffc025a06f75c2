"""Object library: splits, built-asset consistency, Drake loading, drop-to-rest, bad meshes, folders."""
from __future__ import annotations

import os
import shutil

import numpy as np
import pytest
import trimesh

from graspgf_drake.objects import SPLITS, MeshError, ObjectLibrary, quick_object_names
from graspgf_drake.objects.mesh_processing import load_mesh_file
from graspgf_drake.objects.sampling import farthest_point_sampling
from graspgf_drake.objects.ycb import MAX_FOOTPRINT, MIN_SIZE, YCB_EXCLUDED, ycb_files

TABLE_SDF = os.path.join(os.path.dirname(__file__), "..", "models", "sdf", "table.sdf")
BUILT = ["box_000", "mug_000", "ycb_004_sugar_box"]


@pytest.fixture(scope="session")
def lib(tmp_path_factory):
    return ObjectLibrary(tmp_path_factory.mktemp("objects"), seed=0)


def test_splits_nonempty_disjoint_and_deterministic(tmp_path):
    a, b = ObjectLibrary(tmp_path, seed=0), ObjectLibrary(tmp_path, seed=0)
    sets = {s: set(a.names(s)) for s in SPLITS}
    assert all(sets.values()), {s: len(v) for s, v in sets.items()}
    assert not (sets["train"] & sets["seen_unseen"] or sets["train"] & sets["unseen_category"]
                or sets["seen_unseen"] & sets["unseen_category"])
    assert set().union(*sets.values()) == set(a.all_names())
    assert all(a.names(s) == b.names(s) for s in SPLITS)
    assert set(a.categories("unseen_category")) == {"cone", "bowl", "ycb_cup", "ycb_toy"}
    assert not set(a.categories("unseen_category")) & set(a.categories("train"))
    assert set(a.categories("seen_unseen")) <= set(a.categories("train"))
    cyl = [n for n in a.all_names() if n.startswith("cylinder_")]
    assert len(cyl) == 60 and sum(a.split_of(n) == "seen_unseen" for n in cyl) == 12
    assert ObjectLibrary(tmp_path, seed=1).names("seen_unseen") != a.names("seen_unseen")
    ycb = [n for n in a.all_names() if n.startswith("ycb_")]
    assert len(ycb) == 78 - len(YCB_EXCLUDED)
    assert set(a.quick_object_names()) == set(quick_object_names())
    with pytest.raises(ValueError, match="split"):
        a.names("test")
    with pytest.raises(KeyError, match="nonexistent_001"):
        a.get("nonexistent_001")


def test_ycb_exclusions_match_their_rule():
    files = ycb_files(include_excluded=True)
    assert len(files) == 78
    for stem in YCB_EXCLUDED:
        ext = trimesh.load_mesh(files[stem]).extents
        assert min(ext[0], ext[1]) > MAX_FOOTPRINT or max(ext) < MIN_SIZE, (stem, ext)


@pytest.mark.parametrize("name", BUILT)
def test_built_asset_is_consistent_and_loads_in_drake(lib, name):
    from pydrake.all import AddMultibodyPlantSceneGraph, DiagramBuilder, Parser

    asset = lib.get(name)
    info = lib.build_info(name)
    assert asset.name == name and asset.category == lib.category_of(name)
    assert asset.cloud.shape == (1024, 3) and asset.cloud.dtype == np.float32
    assert np.all(np.isfinite(asset.cloud))
    mesh = trimesh.load(asset.mesh_path, force="mesh")
    assert mesh.is_watertight and info["watertight"]
    _, dist, _ = trimesh.proximity.closest_point(mesh, asset.cloud.astype(np.float64))
    assert dist.max() < 1e-3
    assert np.allclose(mesh.center_mass, 0.0, atol=1e-6) and np.allclose(asset.com, 0.0)
    assert asset.rest_height == pytest.approx(-mesh.bounds[0, 2])
    assert np.allclose(asset.extents, mesh.extents)
    assert 0.03 <= asset.mass <= 0.5
    assert np.allclose(asset.inertia, asset.inertia.T) and np.all(np.linalg.eigvalsh(asset.inertia) > 0)
    plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    Parser(plant).AddModels(str(asset.sdf_path))
    plant.Finalize()
    body = plant.GetBodyByName("object")
    assert body.default_mass() == pytest.approx(asset.mass)
    n_geoms = len(plant.GetCollisionGeometriesForBody(body))
    n_pieces = info["n_collision_pieces"]
    assert n_geoms == n_pieces + info["n_support_spheres"] and info["n_support_spheres"] >= 3  # flat bottoms
    if name.startswith("mug"):
        assert info["collision"] == "coacd" and 2 <= n_pieces <= 8
    else:
        assert info["collision"] == "convex_hull" and n_pieces == 1


def test_cache_is_reused_and_invalidated(lib, tmp_path):
    first = lib.get("box_000")
    sdf_mtime = first.sdf_path.stat().st_mtime_ns
    again = ObjectLibrary(lib.cache_dir, seed=0).get("box_000")
    assert again.sdf_path.stat().st_mtime_ns == sdf_mtime
    assert np.array_equal(again.cloud, first.cloud)
    # A half-written entry (as left by a killed process that bypassed the atomic publish) is rebuilt.
    cache = tmp_path / "cache"
    built = ObjectLibrary(cache).get("box_001")
    (built.sdf_path.parent / "asset.npz").unlink()
    assert ObjectLibrary(cache).get("box_001").mass == pytest.approx(built.mass)
    # Another seed gives another box_001 in the same cache folder.
    other = ObjectLibrary(cache, seed=5).get("box_001")
    assert not np.allclose(other.extents, built.extents)
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("name", ["box_000", "mug_000", "capsule_000", "ycb_004_sugar_box"])
def test_object_dropped_on_table_comes_to_rest(lib, name):
    from pydrake.all import (AddMultibodyPlant, DiagramBuilder, MultibodyPlantConfig, Parser,
                             RigidTransform, Simulator)

    asset = lib.get(name)
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="sap"), builder)
    Parser(plant).AddModels(TABLE_SDF)  # static model: welded to the world at the origin
    Parser(plant).AddModels(str(asset.sdf_path))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    body = plant.GetBodyByName("object")
    plant.SetFreeBodyPose(plant_context, body, RigidTransform([0.0, 0.0, asset.rest_height + 0.02]))
    Simulator(diagram, context).AdvanceTo(1.5)
    pose = plant.EvalBodyPoseInWorld(plant_context, body)
    speed = plant.EvalBodySpatialVelocityInWorld(plant_context, body).translational()
    assert np.linalg.norm(speed) < 0.01
    assert abs(pose.translation()[2] - asset.rest_height) < 0.005


def _write_line_obj(path):
    v = np.c_[np.linspace(0, 0.1, 6), np.zeros(6), np.zeros(6)]
    path.write_text("".join(f"v {a} {b} {c}\n" for a, b, c in v) + "f 1 2 3\nf 2 3 4\nf 4 5 6\n")


@pytest.mark.parametrize("case,reason", [("missing.obj", "cannot read"), ("empty.stl", "empty file"),
                                         ("garbage.obj", "no faces"), ("line.obj", "degenerate")])
def test_bad_meshes_raise_mesh_error_naming_file_and_reason(tmp_path, case, reason):
    path = tmp_path / case
    if case == "empty.stl":
        path.write_bytes(b"")
    elif case == "garbage.obj":
        path.write_bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    elif case == "line.obj":
        _write_line_obj(path)
    with pytest.raises(MeshError) as err:
        load_mesh_file(path)
    assert err.value.path == path and reason in err.value.reason and str(path) in str(err.value)
    folder = tmp_path / "f"
    folder.mkdir()
    if path.exists():
        shutil.copy(path, folder / case)
        with pytest.raises(MeshError, match=reason):
            ObjectLibrary.from_folder(folder, tmp_path / "cache").get(f"folder_{path.stem}")
        assert not (tmp_path / "cache" / f"folder_{path.stem}").exists()


def test_latin1_obj_loads_without_optional_decoders(tmp_path):
    """A valid OBJ with a Latin-1 comment (not UTF-8) loads; no charset detector is needed."""
    path = tmp_path / "caf\u00e9.obj"
    box = trimesh.creation.box(extents=[0.05, 0.06, 0.08])
    body = "".join(f"v {a} {b} {c}\n" for a, b, c in box.vertices)
    body += "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in box.faces)
    path.write_bytes("# mod\u00e8le fa\u00e7ade\n".encode("latin-1") + body.encode("ascii"))
    mesh = load_mesh_file(path)
    assert len(mesh.faces) == 12 and np.allclose(mesh.extents, [0.05, 0.06, 0.08])


def test_from_folder_builds_user_meshes(tmp_path):
    folder = tmp_path / "meshes"
    (folder / "jar").mkdir(parents=True)
    trimesh.creation.box(extents=[0.05, 0.06, 0.08]).export(folder / "brick.obj")
    jar = trimesh.creation.cylinder(radius=30.0, height=90.0, sections=32)  # millimetres
    jar.export(folder / "jar" / "tall.stl")
    lib = ObjectLibrary.from_folder(folder, tmp_path / "cache")
    assert lib.all_names() == ["folder_brick", "folder_jar_tall"]
    assert lib.category_of("folder_brick") == "brick" and lib.category_of("folder_jar_tall") == "jar"
    brick, tall = lib.get("folder_brick"), lib.get("folder_jar_tall")
    assert brick.source == "folder" and np.allclose(brick.extents, [0.05, 0.06, 0.08])
    assert np.allclose(tall.extents, [0.06, 0.06, 0.09], atol=1e-4) and lib.build_info("folder_jar_tall")["scale"] == 1e-3
    assert tall.rest_height == pytest.approx(0.045, abs=1e-4)


def test_farthest_point_sampling_spreads_points():
    pts = np.random.default_rng(0).uniform(size=(4000, 3))
    idx = farthest_point_sampling(pts, 200, np.random.default_rng(1))
    assert len(set(idx.tolist())) == 200
    chosen = pts[idx]
    d = np.linalg.norm(chosen[:, None] - chosen[None], axis=-1) + np.eye(200) * 9
    rand = pts[:200]
    dr = np.linalg.norm(rand[:, None] - rand[None], axis=-1) + np.eye(200) * 9
    assert d.min() > 2 * dr.min()


@pytest.mark.slow
@pytest.mark.parametrize("category", ["box", "cylinder", "sphere", "capsule", "ellipsoid", "cone", "bottle",
                                      "mug", "bowl"])
def test_every_procedural_category_builds_and_rests(lib, category):
    name = f"{category}_001"
    asset = lib.get(name)
    assert asset.cloud.shape == (1024, 3) and 0.03 <= asset.mass <= 0.5
    test_object_dropped_on_table_comes_to_rest(lib, name)


@pytest.mark.slow
def test_included_ycb_meshes_pass_the_size_rule():
    for stem, path in ycb_files().items():
        ext = trimesh.load_mesh(path).extents
        assert not (min(ext[0], ext[1]) > MAX_FOOTPRINT or max(ext) < MIN_SIZE), (stem, ext)
