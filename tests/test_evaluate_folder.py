"""Issue 14: ``python -m graspgf_drake.evaluate --folder DIR`` in one command: the folder's meshes built as
objects, their target grasps synthesised and verified (resumable, ``OUT/folder_grasps.npz``) with the
evaluation's own object library, the policies evaluated on them as the split ``folder``, the report
written; objects that end with no verified grasp are named, never dropped silently."""
from __future__ import annotations

import json
import types

import pytest
import trimesh

# The synthesis budget of these tests (the CLI's default is the synthesis CLI's real one).
TINY = ["--synthesis-candidates", "8", "--synthesis-iterations", "100", "--synthesis-verify-max", "3"]


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    """A 5 x 6 x 8 cm brick (graspable) and a 25 cm crate (too big for one hand), in metres, and an
    object cache shared by the tests of this module."""
    root = tmp_path_factory.mktemp("folder_eval")
    folder = root / "meshes"
    folder.mkdir()
    trimesh.creation.box(extents=[0.05, 0.06, 0.08]).export(folder / "brick.obj")
    trimesh.creation.box(extents=[0.25, 0.25, 0.25]).export(folder / "crate.stl")
    return {"folder": folder, "cache": root / "cache"}


def _cli(args, capsys):
    from graspgf_drake.evaluate import main

    try:
        rc = main(args)
    except SystemExit as e:  # argparse errors: exit 2
        rc = e.code
    return rc, capsys.readouterr().err.strip()


def _errors(err: str) -> list[str]:
    return [line for line in err.splitlines() if "error:" in line]


def test_folder_without_meshes_and_folder_options_without_folder_are_one_line(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("not a mesh")
    rc, err = _cli(["--policies", "scripted", "--splits", "--folder", str(empty), "--out", str(tmp_path / "o")], capsys)
    assert rc == 1 and len(err.splitlines()) == 1 and "no mesh files" in err and ".obj" in err
    for extra in (["--scale", "0.01"], ["--units", "mm"], ["--synthesis-candidates", "4"]):
        rc, err = _cli(["--policies", "scripted", "--splits", "x", "--out", str(tmp_path / "o")] + extra, capsys)
        assert rc == 2 and len(err.splitlines()) == 1 and f"{extra[0]}: only with --folder DIR" in err
    rc, err = _cli(["--policies", "scripted", "--folder", str(empty), "--scale", "-1"], capsys)
    assert rc == 2 and len(err.splitlines()) == 1 and "--scale" in err
    rc, err = _cli(["--policies", "scripted", "--folder", str(empty), "--synthesis-iterations", "0"], capsys)
    assert rc == 2 and "--synthesis-iterations 0: must be >= 1" in err
    assert not (tmp_path / "o").exists()


def test_folder_synthesis_gets_the_evaluations_library_and_budget(meshes, tmp_path, capsys, monkeypatch):
    """The wiring, without a real synthesis: synthesize.run gets the folder's object names, the same
    ObjectLibrary arguments as the rollouts (folders, units / scale), the --synthesis-* budget (the real
    defaults without them), OUT/folder_grasps.npz; no verified grasp at all is a one-line error."""
    from graspgf_drake.grasps import synthesize
    from graspgf_drake.objects import ObjectLibrary

    calls = []

    def fake_run(names, out, cache_dir, settings, workers=1, quiet=False, library=None, meta=None):
        calls.append({"names": names, "out": out, "cache_dir": cache_dir, "settings": settings, "library": library,
                      "meta": meta})
        return types.SimpleNamespace(progress={"objects": {n: {"n_kept": 0, "n_tested": 3, "n_verified": 0}
                                                           for n in names}})

    monkeypatch.setattr(synthesize, "run", fake_run)
    out = tmp_path / "o"
    base = ["--policies", "scripted", "--splits", "--folder", str(meshes["folder"]), "--cache-dir", str(meshes["cache"]),
            "--workers", "1", "--no-progress"]
    rc, err = _cli(base + ["--out", str(out), "--scale", "1", "--synthesis-candidates", "4", "--synthesis-keep", "2"],
                   capsys)
    assert rc == 1 and len(_errors(err)) == 1, err
    assert "no verified grasp for any of its 2 mesh(es)" in err and "folder_brick" in err and "folder_crate" in err
    (call,) = calls
    assert call["names"] == ["folder_brick", "folder_crate"] and call["out"] == out / "folder_grasps.npz"
    assert call["library"]["folders"] == [str(meshes["folder"])] and call["library"]["scale"] == 1.0
    assert call["library"]["cache_dir"] == str(meshes["cache"]) == str(call["cache_dir"])
    assert set(call["names"]) <= set(ObjectLibrary(**call["library"]).all_names())  # names resolve alike
    assert call["meta"] == {"split": "folder", "library": {k: v for k, v in call["library"].items() if k != "cache_dir"}}
    s = call["settings"]
    assert (s.candidates, s.keep, s.iterations) == (4, 2, synthesize.SynthesisSettings.iterations)
    calls.clear()
    rc, err = _cli(base + ["--out", str(tmp_path / "o2")], capsys)
    assert rc == 1 and calls[0]["settings"] == synthesize.SynthesisSettings()  # the real budget by default
    assert calls[0]["library"]["units"] == "auto" and calls[0]["library"]["scale"] is None

    # grasps synthesised for other units are not reused for these
    out.mkdir(exist_ok=True)
    (out / "folder_grasps.npz.progress.json").write_text(json.dumps(
        {"objects": {}, "split": "folder", "library": {**calls[0]["meta"]["library"], "units": "cm"}}))
    calls.clear()
    rc, err = _cli(base + ["--out", str(out)], capsys)
    assert rc == 1 and len(_errors(err)) == 1 and "synthesised for other objects (units: 'cm', now 'auto')" in err
    assert not calls


def test_evaluate_folder_end_to_end_and_resumes(meshes, tmp_path, capsys, monkeypatch):
    from graspgf_drake.evaluation.store import load_records
    from graspgf_drake.grasps import dataset as dsio
    from graspgf_drake.grasps import synthesize

    out = tmp_path / "eval"
    argv = ["--policies", "scripted", "--splits", "--folder", str(meshes["folder"]), "--cache-dir", str(meshes["cache"]),
            "--seeds", "0", "--rounds", "1", "--workers", "1", "--no-progress", "--out", str(out)] + TINY
    rc, err = _cli(argv, capsys)
    assert rc == 0, err
    grasps = out / "folder_grasps.npz"
    ds = dsio.load(grasps)
    assert [str(n) for n in ds.object_names] == ["folder_brick"] and len(ds.grasps_of("folder_brick")) >= 1
    progress = json.loads((out / "folder_grasps.npz.progress.json").read_text())
    assert progress["split"] == "folder" and progress["no_verified_grasp"] == ["folder_crate"]
    # the object without a verified grasp is named on the terminal and in the report
    assert "no verified grasp, not evaluated: folder_crate (0 of" in err
    records = load_records(out / "episodes.jsonl")
    assert len(records) == 1 and {(r["split"], r["object"]) for r in records} == {("folder", "folder_brick")}
    report = (out / "results.md").read_text()
    assert "### Split `folder` (1 object)" in report and "| scripted | folder |" in report
    assert "- split `folder`: the meshes of" in report and "1 of 2 with verified grasps" in report
    assert "no verified grasp, not evaluated: `folder_crate`" in report

    # the same command again: nothing synthesised, nothing rolled out again
    stamps = {p.name: p.stat().st_mtime_ns for p in (grasps, out / "folder_grasps.npz.progress.json")}

    def no_synthesis(*a, **k):
        raise AssertionError("resynthesised an object the progress file has")

    monkeypatch.setattr(synthesize, "process_object_safely", no_synthesis)
    rc, err = _cli(argv, capsys)
    assert rc == 0, err
    assert {p.name: p.stat().st_mtime_ns for p in (grasps, out / "folder_grasps.npz.progress.json")} == stamps
    assert ": 1 done, 0 to run" in err and "folder_crate" in err
    assert len(load_records(out / "episodes.jsonl")) == 1
