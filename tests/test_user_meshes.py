"""Issue 13 ("a user's own meshes, end to end") and issue 15 item 10: units, implausible sizes,
non-ASCII names, a stable resting pose checked by a Drake drop test, and `synthesize --folder`."""
from __future__ import annotations

import json
import logging

import numpy as np
import pytest
import trimesh

from graspgf_drake.objects import MeshError, ObjectLibrary
from graspgf_drake.objects.builder import BuildOptions
from graspgf_drake.objects.rest_pose import DROP_MAX_SHIFT, DROP_MAX_TILT, drop_test


def _sphere(path, radius):
    trimesh.creation.icosphere(subdivisions=2, radius=radius).export(path)
    return path


def _lib(folder, cache, **kw):
    return ObjectLibrary.from_folder(folder, cache, **kw)


# --- units ----------------------------------------------------------------------------------------
def test_units_option_scales_folder_meshes_and_implausible_sizes_are_refused(tmp_path):
    folder = tmp_path / "m"
    folder.mkdir()
    _sphere(folder / "ball.obj", 3.5)  # 7 units across
    # auto: 7 units is not a graspable size in metres; read as cm (warned), not as 7 mm
    ball = _lib(folder, tmp_path / "c1").get("folder_ball")
    assert max(ball.extents) == pytest.approx(0.07, rel=0.01)
    assert 300 < ball.mass / (4 / 3 * np.pi * 0.035 ** 3) < 500  # density ~400, not 1e6
    # --scale wins over the guess
    assert max(_lib(folder, tmp_path / "c2", scale=0.02).get("folder_ball").extents) == pytest.approx(0.14, rel=0.01)
    # the user says metres: a 7 m ball is refused, naming the file and its size
    with pytest.raises(MeshError) as err:
        _lib(folder, tmp_path / "c3", units="m").get("folder_ball")
    assert err.value.path == folder / "ball.obj" and "implausible size" in err.value.reason and "700 cm" in str(err.value)
    assert not (tmp_path / "c3" / "folder_ball").exists()
    # a 1 mm ball is refused whatever the units (no density of 6e7 kg/m^3)
    tiny = tmp_path / "t"
    tiny.mkdir()
    _sphere(tiny / "bead.stl", 0.0005)
    for units in ("auto", "m"):
        with pytest.raises(MeshError, match=r"bead\.stl.*implausible size"):
            _lib(tiny, tmp_path / f"c_{units}", units=units).get("folder_bead")
    with pytest.raises(ValueError, match="units"):
        _lib(folder, tmp_path / "c4", units="inch")


def test_guessed_units_are_warned_naming_the_file(tmp_path, caplog):
    folder = tmp_path / "m"
    folder.mkdir()
    trimesh.creation.box(extents=[5.0, 6.0, 8.0]).export(folder / "brick_cm.obj")
    trimesh.creation.box(extents=[0.05, 0.06, 0.08]).export(folder / "brick_m.obj")
    lib = _lib(folder, tmp_path / "c")
    with caplog.at_level(logging.WARNING, logger="graspgf_drake.objects"):
        cm = lib.get("folder_brick_cm")
        lib.get("folder_brick_m")
    guessed = [r.getMessage() for r in caplog.records if "units guessed" in r.getMessage()]
    assert len(guessed) == 1 and str(folder / "brick_cm.obj") in guessed[0] and "read as cm" in guessed[0]
    assert np.allclose(sorted(cm.extents), [0.05, 0.06, 0.08])
    info = lib.build_info("folder_brick_cm")
    assert info["units"] == "cm" and info["units_guessed"] and any("units guessed" in n for n in info["notes"])
    assert lib.build_info("folder_brick_m")["units_guessed"] is False


# --- names ----------------------------------------------------------------------------------------
def test_non_ascii_mesh_names_are_stable_ascii_and_do_not_collide(tmp_path):
    names = ["caf\u00e9.obj", "caf\u00e8.obj", "cafe.obj", "\u676f\u5b50.stl", "\u676f.stl", "a-b.obj", "a_b.obj",
             "sub/x.obj", "sub_x.obj"]
    for folder in (tmp_path / "one", tmp_path / "two"):
        for n in names:
            (folder / n).parent.mkdir(parents=True, exist_ok=True)
            trimesh.creation.box(extents=[0.05, 0.06, 0.08]).export(folder / n)
    a = _lib(tmp_path / "one", tmp_path / "c")
    b = _lib(tmp_path / "two", tmp_path / "c")  # same relative paths elsewhere: same names
    got = a.all_names()
    assert len(got) == len(names) and got == b.all_names()
    assert all(n.isascii() and n.replace("_", "").isalnum() for n in got), got
    assert "folder_cafe" in got  # a plain name is kept as it was
    assert sum(n.startswith("folder_cafe_") for n in got) == 2  # café, cafè: transliterated + hash
    assert a.category_of("folder_cafe") == "cafe"
    asset = a.get(next(n for n in got if n.startswith("folder_cafe_")))
    from pydrake.all import AddMultibodyPlantSceneGraph, DiagramBuilder, Parser
    plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    Parser(plant).AddModels(str(asset.sdf_path))  # a valid SDF model name


def test_category_per_folder_or_file_and_a_split_of_the_users(tmp_path):
    folder = tmp_path / "mine"
    (folder / "jars").mkdir(parents=True)
    for rel in ("jars/a.obj", "jars/b.obj", "brick.obj"):
        trimesh.creation.box(extents=[0.05, 0.06, 0.08]).export(folder / rel)
    per_folder = _lib(folder, tmp_path / "c", category_per="folder", folder_split="held_out")
    assert [per_folder.category_of(n) for n in per_folder.all_names()] == ["mine", "jars", "jars"]
    assert per_folder.names("held_out") == per_folder.all_names() and per_folder.names("train") == []
    per_file = _lib(folder, tmp_path / "c", category_per="file")
    assert len(set(map(per_file.category_of, per_file.all_names()))) == 3
    # the library can be rebuilt from its config in another process (what synthesis workers do)
    again = ObjectLibrary(**per_folder.config())
    assert again.names("held_out") == per_folder.names("held_out")
    full = ObjectLibrary(tmp_path / "c", folders=[folder], folder_split="held_out")
    assert full.names("held_out") == per_folder.all_names() and "box_000" in full.names("train") + full.names("seen_unseen")


# --- resting pose ---------------------------------------------------------------------------------
def _independent_drop(asset, height=0.02, seconds=1.5):
    """Dropped from 2 cm (as test_objects does): how far the object ends from its rest."""
    from pydrake.all import AddMultibodyPlant, DiagramBuilder, MultibodyPlantConfig, Parser, RigidTransform, Simulator
    from graspgf_drake.model_paths import TABLE_SDF
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="sap"), builder)
    Parser(plant).AddModels(str(TABLE_SDF))
    Parser(plant).AddModels(str(asset.sdf_path))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyContextFromRoot(context)
    body = plant.GetBodyByName("object")
    plant.SetFreeBodyPose(pc, body, RigidTransform([0.0, 0.0, asset.rest_height + height]))
    Simulator(diagram, context).AdvanceTo(seconds)
    X = plant.EvalBodyPoseInWorld(pc, body)
    return np.hypot(*X.translation()[:2]), abs(X.translation()[2] - asset.rest_height), X.rotation().ToAngleAxis().angle()


def test_unstably_stored_meshes_are_put_in_a_stable_rest_that_passes_the_drop_test(tmp_path):
    folder = tmp_path / "m"
    folder.mkdir()
    box = trimesh.creation.box(extents=[0.05, 0.06, 0.09])
    box.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 4, [1, 0, 0]))  # on an edge
    box.export(folder / "box_on_edge.obj")
    cone = trimesh.creation.cone(radius=0.04, height=0.1, sections=32)
    cone.apply_transform(trimesh.transformations.rotation_matrix(np.pi, [1, 0, 0]))  # on its tip
    cone.export(folder / "cone_on_tip.stl")
    upright = trimesh.creation.cylinder(radius=0.03, height=0.12, sections=32)
    upright.export(folder / "can.obj")
    lib = _lib(folder, tmp_path / "c")
    kept_file = ObjectLibrary.from_folder(folder, tmp_path / "c_file")
    kept_file.options = BuildOptions(stable_pose_sources=())  # today's behaviour: the file orientation
    for name in ("folder_box_on_edge", "folder_cone_on_tip"):
        asset, info = lib.get(name), lib.build_info(name)
        rest = info["rest_pose"]
        assert rest["source"] == "stable_pose" and rest["drop_test"]["passed"], rest
        assert any("drop test passed" in n for n in info["notes"])
        mesh = trimesh.load(asset.mesh_path, force="mesh")
        hull = mesh.convex_hull
        low = hull.vertices[hull.vertices[:, 2] < hull.bounds[0, 2] + 1e-4]
        assert len(low) >= 3 and np.ptp(low[:, :2], axis=0).min() > 0.02  # rests on a face, not an edge/tip
        assert np.allclose(asset.file_transform[:3, :3] @ asset.file_transform[:3, :3].T, np.eye(3))
        assert info["n_support_spheres"] >= 3
        shift, sink, tilt = _independent_drop(asset)
        assert shift < DROP_MAX_SHIFT and sink < DROP_MAX_SHIFT and tilt < DROP_MAX_TILT, (name, shift, sink, tilt)
        # in the file orientation the same object does not stay put
        stored = kept_file.get(name)
        moved = drop_test(stored.sdf_path, stored.rest_height, float(np.linalg.norm(stored.extents)))
        assert not moved.passed, (name, moved)
    # the cone's flat base is down and its COM sits below half its height
    cone_mesh = trimesh.load(lib.get("folder_cone_on_tip").mesh_path, force="mesh")
    assert -cone_mesh.bounds[0, 2] == pytest.approx(0.025, abs=1e-3)
    # a mesh already standing keeps its file orientation
    can = lib.get("folder_can")
    assert lib.build_info("folder_can")["rest_pose"]["source"] == "file"
    assert np.allclose(can.file_transform[:3, :3], np.eye(3), atol=1e-6)


# --- CLIs -----------------------------------------------------------------------------------------
def _run(main, argv, capsys):
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    return code, capsys.readouterr().err


def test_folder_clis_refuse_bad_units_and_sizes_in_one_line(tmp_path, capsys):
    from graspgf_drake.grasps.synthesize import main as synthesize
    from graspgf_drake.objects.__main__ import main as objects
    folder = tmp_path / "m"
    folder.mkdir()
    _sphere(folder / "bead.obj", 0.0005)
    trimesh.creation.box(extents=[0.05, 0.06, 0.08]).export(folder / "brick.obj")
    out = tmp_path / "out" / "g.npz"
    code, err = _run(synthesize, ["--folder", str(folder), "--split-name", "mine", "--out", str(out),
                                  "--scale", "-1"], capsys)
    assert code == 2 and "--scale" in err and len(err.strip().splitlines()) == 1
    code, err = _run(synthesize, ["--folder", str(folder), "--out", str(out)], capsys)
    assert code == 2 and "--split-name" in err
    code, err = _run(synthesize, ["--folder", str(folder), "--split-name", "mine", "--out", str(out),
                                  "--cache-dir", str(tmp_path / "c")], capsys)
    lines = [line for line in err.splitlines() if "error" in line]
    assert code == 1 and len(lines) == 1 and "bead.obj" in lines[0] and "implausible size" in lines[0]
    assert "Traceback" not in err and not (tmp_path / "out").exists()
    code = objects(["--folder", str(folder), "--no-ycb", "--no-procedural", "--units", "m",
                    "--cache-dir", str(tmp_path / "c"), "--build", "5"])
    out, _ = capsys.readouterr()  # the build lines are on stdout
    assert code == 1 and "FAILED folder_bead" in out and "implausible size" in out  # 1 mm across
    assert "FAILED folder_brick" not in out and "folder_brick: " in out  # 8 cm in metres: fine
    code, err = _run(synthesize, ["--out", str(out), "--names", "folder_brick"], capsys)
    assert code == 2 and "--folder" in err and not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def folder_run(tmp_path_factory):
    """`synthesize --folder` on a small brick (graspable) and a 25 cm crate (not graspable by one hand)."""
    import contextlib
    import io

    from graspgf_drake.grasps.synthesize import main
    root = tmp_path_factory.mktemp("user_meshes")
    folder = root / "my meshes"
    folder.mkdir()
    trimesh.creation.box(extents=[5.0, 6.0, 8.0]).export(folder / "brick.obj")  # centimetres
    trimesh.creation.box(extents=[0.25, 0.25, 0.25]).export(folder / "crate.stl")
    out = root / "out" / "held_out.npz"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["--folder", str(folder), "--split-name", "held_out", "--out", str(out),
                     "--cache-dir", str(root / "cache"), "--candidates", "8", "--iterations", "100",
                     "--verify-max", "3", "--category-per", "file"])
    return {"code": code, "err": err.getvalue(), "out": out, "folder": folder, "cache": root / "cache"}


def test_synthesize_folder_end_to_end_reports_objects_without_grasps(folder_run):
    from graspgf_drake.grasps import dataset as dsio
    assert folder_run["code"] == 0, folder_run["err"]
    ds = dsio.load(folder_run["out"])
    assert [str(n) for n in ds.object_names] == ["folder_brick"] and len(ds) >= 1
    progress = json.loads(folder_run["out"].with_name("held_out.npz.progress.json").read_text())
    assert progress["split"] == "held_out" and progress["library"]["folders"] == [str(folder_run["folder"])]
    assert progress["no_verified_grasp"] == ["folder_crate"] and progress["objects"]["folder_crate"]["n_kept"] == 0
    last = folder_run["err"].strip().splitlines()[-1]
    assert "no verified grasp" in last and "folder_crate" in last and "folder_brick" not in last
    assert "units guessed" in folder_run["err"] and "brick.obj" in folder_run["err"]  # centimetres guessed, and said


def test_evaluate_and_env_take_folder_objects(folder_run, tmp_path, capsys):
    from graspgf_drake.task.evaluate import main as evaluate
    from systems.grasp_env import make_env_fn
    argv = ["--grasps", str(folder_run["out"]), "--cache-dir", str(folder_run["cache"]), "--episodes", "1",
            "--json", str(tmp_path / "r.json")]
    code, err = _run(evaluate, argv, capsys)
    assert code == 1 and "folder_brick" in err and "--folder" in err and not (tmp_path / "r.json").exists()
    try:
        evaluate(argv + ["--folder", str(folder_run["folder"])])
    except SystemExit as e:
        assert not e.code, capsys.readouterr().err
    rows = json.loads((tmp_path / "r.json").read_text())["episodes"]
    assert [r["object"] for r in rows] == ["folder_brick"]
    env = make_env_fn(str(folder_run["out"]), ["folder_brick"], str(folder_run["cache"]), seed=0,
                      library={"folders": [str(folder_run["folder"])]})()
    obs, info = env.reset(seed=1)
    assert info["object"] == "folder_brick" and obs["cloud"].shape == (1024, 3)


def test_objects_cli_builds_in_worker_processes_as_in_one(tmp_path, capsys):
    """`--workers 2` builds every object once (the same meta.json as a one-process build) and still
    names the mesh that failed; the exit code says a build failed."""
    from graspgf_drake.objects.__main__ import main as objects
    folder = tmp_path / "m"
    folder.mkdir()
    _sphere(folder / "bead.obj", 0.0005)
    _sphere(folder / "ball.obj", 0.03)
    trimesh.creation.box(extents=[0.05, 0.06, 0.08]).export(folder / "brick.obj")
    runs = {}
    for workers in (1, 2):
        cache = tmp_path / f"c{workers}"
        code = objects(["--folder", str(folder), "--no-ycb", "--no-procedural", "--cache-dir", str(cache),
                        "--build", "5", "--workers", str(workers)])
        out, err = capsys.readouterr()  # one line per object on stdout, the progress bar on stderr
        assert code == 1 and "FAILED folder_bead" in out and "folder_brick: " in out and "Traceback" not in err
        built = sorted(p.parent.name for p in cache.rglob("meta.json"))
        runs[workers] = {n: json.loads(next(cache.rglob(f"{n}/meta.json")).read_text()) for n in built}
    assert sorted(runs[1]) == sorted(runs[2]) and len(runs[1]) == 2
    def outcome(meta):  # what was built, without the build's own wall times
        rest = {k: v for k, v in meta["rest_pose"].items() if k != "tried"}
        rest["drop_test"] = {k: v for k, v in rest["drop_test"].items() if k != "seconds"}
        return [meta[k] for k in ("fingerprint", "scale", "collision", "n_collision_pieces")] + [rest]
    for name, meta in runs[1].items():
        assert outcome(runs[2][name]) == outcome(meta), name
    code, err = _run(objects, ["--build", "1", "--workers", "0", "--cache-dir", str(tmp_path / "c0")], capsys)
    assert code == 2 and "--workers" in err and not (tmp_path / "c0").exists()
