"""Grasp verification in Drake and the `python -m systems.simulate` entry point, on real synthesised grasps."""

import subprocess
import sys

import numpy as np
import pytest

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps import dataset as dsio
from systems.grasp_verifier import GraspVerifier
from graspgf_drake.objects import ObjectLibrary


@pytest.fixture(scope="module")
def first_grasp(quick_grasps, object_cache):
    ds = dsio.load(quick_grasps)
    name = str(ds.object_names[ds.object_index[0]])
    return ObjectLibrary(cache_dir=object_cache).get(name), ds, 0


def test_verifier_accepts_a_verified_grasp(first_grasp):
    obj, ds, i = first_grasp
    # the exact grasp (synthesis also passed it once displaced by a random 3 mm / 0.03 rad; another
    # random displacement may land just outside the success rule)
    ok, results = GraspVerifier(obj).verify(ds.joints[i], ds.wrist_pos[i], ds.wrist_quat[i], trials=1)
    assert ok, [r.summary() for r in results]
    assert results[0].lift_height > 0.1


def test_verifier_rejects_an_open_hand(first_grasp):
    obj, ds, i = first_grasp
    ok, results = GraspVerifier(obj).verify(hd.open_hand(), ds.wrist_pos[i], ds.wrist_quat[i])
    assert not ok
    assert results[0].lift_height < 0.05


def test_verifier_rejects_a_hand_far_from_the_object(first_grasp):
    obj, ds, i = first_grasp
    ok, _ = GraspVerifier(obj).verify(ds.joints[i], ds.wrist_pos[i] + np.array([0, 0, 0.3]), ds.wrist_quat[i])
    assert not ok


def _simulate(*args):
    return subprocess.run([sys.executable, "-m", "systems.simulate", *args], capture_output=True, text=True,
                          timeout=600)


def test_simulate_help():
    r = _simulate("--help")
    assert r.returncode == 0 and "--object" in r.stdout and "--html" in r.stdout


def test_simulate_grasps_an_easy_object(quick_grasps, object_cache):
    ds = dsio.load(quick_grasps)
    name = str(ds.object_names[ds.object_index[0]])
    outcomes = []
    for seed in range(3):
        r = _simulate("--object", name, "--seed", str(seed), "--grasps", str(quick_grasps), "--policy", "scripted",
                      "--cache-dir", str(object_cache))
        assert r.returncode == 0, r.stderr[-2000:]
        assert "posture:" in r.stdout and "stability:" in r.stdout
        outcomes.append("success: True" in r.stdout)
        if outcomes[-1]:
            break
    assert any(outcomes), r.stdout


def test_simulate_bad_object_name(quick_grasps, object_cache):
    r = _simulate("--object", "no_such_thing", "--grasps", str(quick_grasps), "--cache-dir", str(object_cache))
    assert r.returncode != 0 and "no_such_thing" in (r.stderr + r.stdout)


def test_evaluate_without_approach_collision_leaves_object_still(quick_grasps, object_cache):
    from graspgf_drake.task.evaluate import evaluate, make_policy
    ds = dsio.load(quick_grasps)
    lib = ObjectLibrary(cache_dir=object_cache)
    name = str(ds.object_names[ds.object_index[0]])
    sub = dsio.GraspDataset(ds.joints, ds.wrist_pos, ds.wrist_quat, ds.object_index, ds.object_names,
                            ds.object_pose, ds.clouds)
    summary, rows = evaluate(sub, {name: lib.get(name)}, make_policy("scripted", None), episodes=2,
                             collision_during_approach=False, progress=False)
    assert summary.episodes == 2
    # With hand-object contact off until the lift, the hand cannot push the object during the approach.
    assert all(r["translation_cm"] < 0.05 for r in rows), rows
