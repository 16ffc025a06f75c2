"""Re-verification of a data set under today's task: failing grasps go, passing ones stay, resumable."""

import json
import shutil

import numpy as np
import pytest

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps import dataset as dsio
from graspgf_drake.grasps import reverify


def _two_grasp_file(quick_grasps, tmp_path):
    """The quick set's first grasp, and a copy of it with the hand open (which cannot lift anything)."""
    ds = dsio.load(quick_grasps)
    i = int(ds.grasps_of(str(ds.object_names[ds.object_index[0]]))[0])
    k = ds.object_index[i]
    part = dsio.GraspDataset(np.stack([ds.joints[i], hd.open_hand()]), np.stack([ds.wrist_pos[i]] * 2),
                             np.stack([ds.wrist_quat[i]] * 2), np.zeros(2, np.int64), ds.object_names[k:k + 1],
                             ds.object_pose[k:k + 1], ds.clouds[k:k + 1])
    path = tmp_path / "two.npz"
    dsio.save(part, path)
    return path, str(ds.object_names[k])


def test_subset_drops_grasps_and_empty_objects(quick_grasps):
    ds = dsio.load(quick_grasps)
    first = ds.grasps_of(str(ds.object_names[0]))
    keep = np.ones(len(ds), bool)
    keep[first] = False
    out = reverify.subset(ds, keep)
    assert len(out) == len(ds) - len(first) and str(ds.object_names[0]) not in out.object_names
    for n in out.object_names:  # every remaining grasp still points at its own object's cloud
        np.testing.assert_array_equal(out.joints[out.grasps_of(n)], ds.joints[ds.grasps_of(n)])
        np.testing.assert_array_equal(out.clouds[list(out.object_names).index(n)],
                                      ds.clouds[list(ds.object_names).index(n)])


def test_reverify_keeps_the_passing_grasp_and_resumes(quick_grasps, object_cache, tmp_path):
    path, name = _two_grasp_file(quick_grasps, tmp_path)
    s = reverify.run(path, None, None, object_cache, quiet=True)
    assert (s["tested"], s["passed"], s["grasps_now"]) == (2, 1, 1), s
    ds = dsio.load(path)
    np.testing.assert_allclose(ds.joints[0], dsio.load(quick_grasps).joints[
        dsio.load(quick_grasps).grasps_of(name)[0]])
    progress = json.loads(path.with_name(path.name + ".progress.json").read_text())
    assert progress["objects"][name]["reverified"] == {"scenario": reverify.scenario_tag(None), "tested": 2,
                                                       "passed": 1}
    assert progress["objects"][name]["n_kept"] == 1
    again = reverify.run(path, None, None, object_cache, quiet=True)  # done under this scenario: skipped
    assert again["objects"] == 0 and again["grasps_now"] == 1


def test_reverify_cli_errors_name_the_problem(tmp_path, capsys, quick_grasps):
    assert reverify.main([str(tmp_path / "missing.npz")]) == 1
    assert "no such grasp data set file" in capsys.readouterr().err
    copy = tmp_path / "q.npz"
    shutil.copy(quick_grasps, copy)
    assert reverify.main([str(copy), "--names", "no_such_object"]) == 1
    assert "no grasps of no_such_object" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        reverify.main([str(copy), "--workers", "0"])
    assert e.value.code == 2
