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
