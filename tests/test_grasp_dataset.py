"""The grasp data set file: round trip, validation naming the bad field, atomic writes, resume."""

import json

import numpy as np
import pytest

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps import dataset as dsio
from graspgf_drake.grasps.synthesize import SplitWriter, most_diverse


def _ds(n=4, m=2, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return dsio.GraspDataset(
        joints=rng.uniform(hd.ACTUATED_LOWER, hd.ACTUATED_UPPER, size=(n, 18)),
        wrist_pos=rng.normal(size=(n, 3)) * 0.1, wrist_quat=q / np.linalg.norm(q, axis=1, keepdims=True),
        object_index=np.arange(n) % m, object_names=np.array([f"obj_{k}" for k in range(m)]),
        object_pose=np.tile([0, 0, 0.05, 1, 0, 0, 0.0], (m, 1)),
        clouds=rng.normal(size=(m, 1024, 3)).astype(np.float32))


def test_roundtrip(tmp_path):
    ds = _ds()
    p = dsio.save(ds, tmp_path / "g.npz")
    back = dsio.load(p)
    np.testing.assert_array_equal(back.joints, ds.joints)
    np.testing.assert_allclose(back.clouds, ds.clouds, atol=1e-3 * np.abs(ds.clouds).max())  # stored as float16
    assert back.clouds.dtype == np.float32
    assert list(back.object_names) == ["obj_0", "obj_1"]
    np.testing.assert_allclose(np.load(p)["joints_normalised"], hd.normalise_joints(ds.joints))
    assert list(back.grasps_of("obj_1")) == [1, 3]


@pytest.mark.parametrize("field,value,match", [
    ("joints", np.zeros((4, 17)), "joints"),
    ("wrist_quat", np.full((4, 4), np.nan), "wrist_quat"),
    ("object_index", np.array([0, 1, 2, 0]), "object_index"),
    ("clouds", np.zeros((2, 1000, 3), np.float32), "clouds"),
])
def test_bad_field_is_named(tmp_path, field, value, match):
    ds = _ds()
    p = dsio.save(ds, tmp_path / "g.npz")
    z = dict(np.load(p))
    z[field] = value
    np.savez(p, **z)
    with pytest.raises(dsio.DatasetError, match=match):
        dsio.load(p)


def test_bad_files(tmp_path):
    with pytest.raises(dsio.DatasetError, match="no such"):
        dsio.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(dsio.DatasetError, match="cannot read"):
        dsio.load(junk)
    p = dsio.save(_ds(), tmp_path / "g.npz")
    z = dict(np.load(p))
    z.pop("wrist_pos")
    np.savez(p, **z)
    with pytest.raises(dsio.DatasetError, match="missing field 'wrist_pos'"):
        dsio.load(p)
    with pytest.raises(dsio.DatasetError, match="joint limits"):
        bad = _ds()
        bad.joints[0, 0] = 3.0
        dsio.validate(bad)


def test_extend_merges_objects():
    a, b = _ds(4, 2, 0), _ds(2, 1, 1)
    c = a.extend(b)
    assert len(c) == 6 and len(c.object_names) == 2
    assert list(c.grasps_of("obj_0")) == [0, 2, 4, 5]


def _result(name, k):
    rng = np.random.default_rng(k)
    kept = [{"joints": rng.uniform(hd.ACTUATED_LOWER, hd.ACTUATED_UPPER), "wrist_pos": rng.normal(size=3) * 0.1,
             "wrist_quat": np.array([1.0, 0, 0, 0]), "energy": float(i)} for i in range(k)]
    return {"name": name, "kept": kept, "n_candidates": 8, "n_tested": 4, "n_verified": k, "t_optimise": 1.0,
            "t_total": 2.0, "object_pose": np.array([0, 0, 0.05, 1, 0, 0, 0.0]),
            "cloud": np.zeros((1024, 3), np.float32)}


def test_split_writer_resumes_and_loses_nothing(tmp_path):
    out = tmp_path / "train.npz"
    w = SplitWriter(out)
    w.add(_result("a", 3))
    w.add(_result("b", 0))
    # A "killed" run: a fresh writer sees what was written, including the object with no grasp.
    w2 = SplitWriter(out)
    assert w2.done("a") and w2.done("b") and not w2.done("c")
    assert len(w2.ds) == 3
    w2.add(_result("c", 2))
    assert len(dsio.load(out)) == 5
    # Progress lost but data written (kill between the two writes): the object still counts as done.
    (tmp_path / "train.npz.progress.json").write_text(json.dumps({"objects": {}}))
    assert SplitWriter(out).done("c")
    assert not list(tmp_path.glob("*.tmp*")), "temporary files left behind"


def test_most_diverse_picks_spread():
    base = {"joints": np.zeros(18), "wrist_quat": np.array([1.0, 0, 0, 0]), "energy": 0.0}
    grasps = [dict(base, wrist_pos=np.array([x, 0, 0.0]), energy=float(i)) for i, x in
              enumerate([0.0, 0.001, 0.002, 0.1, 0.2])]
    chosen = most_diverse(grasps, 3)
    xs = sorted(g["wrist_pos"][0] for g in chosen)
    assert xs == [0.0, 0.1, 0.2]


def test_interleave_categories_covers_every_category_first():
    from graspgf_drake.grasps.synthesize import interleave_categories
    names = ["a_0", "a_1", "a_2", "b_0", "c_0", "c_1"]
    out = interleave_categories(names, lambda n: n.split("_")[0])
    assert out[:3] == ["a_0", "b_0", "c_0"] and sorted(out) == sorted(names)


def test_an_object_that_fails_is_recorded_not_fatal(tmp_path):
    from graspgf_drake.grasps.synthesize import SynthesisSettings, run
    w = run(["no_such_object"], tmp_path / "g.npz", tmp_path / "cache", SynthesisSettings(), quiet=True)
    entry = w.progress["objects"]["no_such_object"]
    assert entry["n_kept"] == 0 and "unknown object" in entry["error"]
    assert not SplitWriter(tmp_path / "g.npz").done("no_such_object")  # retried by a rerun


def test_manifest_counts_grasps_objects_and_yield(tmp_path):
    import json
    from graspgf_drake.grasps import manifest
    d = _ds(n=4, m=2)
    ds = dsio.GraspDataset(d.joints, d.wrist_pos, d.wrist_quat, d.object_index, np.array(["box_000", "box_001"]),
                           d.object_pose, d.clouds)
    dsio.save(ds, tmp_path / "train.npz")
    (tmp_path / "train.npz.progress.json").write_text(json.dumps({"objects": {
        "box_000": {"n_kept": 2, "n_candidates": 32, "n_tested": 5, "n_verified": 3, "t_total": 30.0},
        "box_001": {"n_kept": 2, "n_tested": 4, "n_verified": 2, "t_total": 30.0},
        "cone_000": {"n_kept": 0, "n_tested": 6, "n_verified": 0, "t_total": 20.0}}}))
    assert manifest.main([str(tmp_path)]) == 0
    m = json.loads((tmp_path / "manifest.json").read_text())["splits"]["train"]
    assert (m["grasps"], m["objects_with_grasps"], m["objects_processed"]) == (4, 2, 3)
    assert m["lift_tests_passed"] == 5 and m["lift_tests"] == 15 and m["no_verified_grasp"] == ["cone_000"]
    assert m["categories"]["box"]["grasps"] == 4 and "cone_000" in (tmp_path / "MANIFEST.md").read_text()
    assert m["candidates"] == 32 and m["wall_s"] == 80.0
    assert "| 5 / 15 | 33% | 1 min (0) | 24.0 | 3.0 |" in (tmp_path / "MANIFEST.md").read_text()  # per worker-minute
    assert manifest.main([str(tmp_path / "missing")]) == 1


def test_synthesis_redoes_objects_whose_grasps_left_the_data_file(tmp_path):
    """The progress file says an object kept grasps but the .npz is gone: it is not "done"."""
    import json
    from graspgf_drake.grasps.synthesize import SplitWriter
    out = tmp_path / "demo.npz"
    (tmp_path / "demo.npz.progress.json").write_text(json.dumps({"objects": {
        "cylinder_002": {"n_kept": 3}, "cone_000": {"n_kept": 0}}}))
    w = SplitWriter(out)
    assert not w.done("cylinder_002") and w.done("cone_000")
    w.close()


def test_low_yield_objects_get_another_batch_of_candidates(object_cache):
    """An object with fewer than ``keep`` verified grasps after a batch gets ``extra_rounds`` more."""
    from graspgf_drake.grasps.synthesize import SynthesisSettings, process_object
    from graspgf_drake.objects import quick_object_names

    name = quick_object_names()[0]
    tiny = dict(candidates=2, iterations=20, verify_max=2, keep=5, enough=2)
    one = process_object(name, str(object_cache), SynthesisSettings(**tiny, extra_rounds=0))
    two = process_object(name, str(object_cache), SynthesisSettings(**tiny, extra_rounds=1))
    assert one["n_candidates"] == 2 and two["n_candidates"] == 4  # 2 verified at most per batch < keep 5
    assert one["n_tested"] <= 2 < two["n_tested"] <= 4
    assert len(two["kept"]) >= len(one["kept"])
