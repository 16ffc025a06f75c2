"""Shared fixtures: an object cache and the quick verified grasp set (generated once per session)."""

import pytest


@pytest.fixture(scope="session")
def object_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("objects")


@pytest.fixture(scope="session")
def quick_grasps(object_cache, tmp_path_factory):
    """The quick set: real optimise-then-verify synthesis on a few easy objects (about a minute)."""
    from graspgf_drake.grasps import dataset as dsio
    from graspgf_drake.grasps.synthesize import SynthesisSettings, run
    from graspgf_drake.objects import quick_object_names

    out = tmp_path_factory.mktemp("grasps") / "quick.npz"
    settings = SynthesisSettings(candidates=16, iterations=200, verify_max=6, keep=3, enough=3, extra_rounds=0)
    run(quick_object_names()[:3], out, object_cache, settings, quiet=True)
    ds = dsio.load(out)
    assert len(ds) > 0, "the quick synthesis verified no grasp at all"
    return out


def one_grasp_dataset(obj, joints):
    """A one-grasp dataset on ``obj``: ``joints`` at a fixed wrist pose beside the object at rest (not verified)."""
    import numpy as np

    from graspgf_drake.grasps import dataset as dsio
    return dsio.GraspDataset(joints=np.asarray(joints)[None], wrist_pos=np.array([[-0.08, -0.05, 0.0]]),
                             wrist_quat=np.array([[0.5, 0.5, -0.5, 0.5]]), object_index=np.zeros(1, np.int64),
                             object_names=np.array([obj.name]), object_pose=np.array([[0, 0, obj.rest_height, 1, 0, 0, 0]]),
                             clouds=obj.cloud[None])


@pytest.fixture(scope="session")
def one_grasp():
    """:func:`one_grasp_dataset`, for tests that build the one-grasp set of their own object or posture."""
    return one_grasp_dataset


@pytest.fixture(scope="session")
def demo_grasp_file(object_cache, tmp_path_factory):
    """One grasp of the demo object ``cylinder_002``: the generic power posture at a fixed wrist pose
    (not verified), saved as a grasp file: the smallest real input of the env-level CLIs."""
    from graspgf_drake.grasps import dataset as dsio
    from graspgf_drake.objects import ObjectLibrary
    from graspgf_drake.task.scripted import power_grasp_posture

    obj = ObjectLibrary(cache_dir=object_cache).get("cylinder_002")
    return dsio.save(one_grasp_dataset(obj, power_grasp_posture()), tmp_path_factory.mktemp("demo_grasp") / "g.npz")
