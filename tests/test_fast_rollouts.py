"""The RL configuration's wrist path on a C++ trajectory source: same path, same outcome, no Python
system on the plant-step path (issue 12)."""

import numpy as np
import pytest

from graspgf_drake.grasps import dataset as dsio
from graspgf_drake.objects import ObjectLibrary
from graspgf_drake.scenario import Scenario, ScenarioError, load_scenario
from graspgf_drake.task.sampler import EpisodeSampler
from systems.episode import GraspEpisode
from systems.policies import make_policy


@pytest.fixture(scope="module")
def one_object(quick_grasps, object_cache):
    ds = dsio.load(quick_grasps)
    name = str(ds.object_names[ds.object_index[0]])
    return ds, name, ObjectLibrary(cache_dir=object_cache).get(name)


def _run(scenario, ds, name, obj, seed=0):
    sampler = EpisodeSampler(ds, {name: obj}, pattern_split="test", mix=False, task=scenario.task)
    _, _, spec = sampler.sample(np.random.default_rng(seed), name)
    ep = GraspEpisode(scenario, obj, policy=make_policy("scripted", None, task=scenario.task))
    ep.reset(spec)
    while ep.ticks < scenario.task.horizon:
        ep.step()
    wrist_end = ep.gd.station.wrist_pose(ep.context)
    return ep, spec, wrist_end, ep.lift_test()


def test_cpp_wrist_path_matches_the_python_wrist_command(one_object):
    ds, name, obj = one_object
    slow = _run(Scenario(), ds, name, obj)
    fast = _run(Scenario(wrist_playback="joint_trajectory"), ds, name, obj)
    ep, spec = fast[0], fast[1]
    names = [ep.diagram.GetSubsystemByName("station").GetSystems()[i].get_name()
             for i in range(len(ep.diagram.GetSubsystemByName("station").GetSystems()))]
    assert "floating_wrist_trajectory" in names and "wrist_pose_to_floating_joints" not in names
    # both reach the grasp's wrist pose at the last tick (within the PD's tracking error)
    for _, spec_k, wrist_end, _ in (slow, fast):
        assert np.linalg.norm(wrist_end[:3] - spec_k.trajectory[-1][:3]) < 0.005
    assert slow[3].success == fast[3].success
    assert abs(slow[3].lift_height - fast[3].lift_height) < 0.1


def test_fast_yaml_is_the_paper_task_with_a_larger_step():
    fast, paper = load_scenario("floating_wrist_fast.yaml"), load_scenario("floating_wrist.yaml")
    assert fast.task == paper.task and fast.friction == paper.friction and fast.policy_dt == paper.policy_dt
    assert fast.time_step == pytest.approx(1 / 480) and fast.wrist_playback == "joint_trajectory"
    with pytest.raises(ScenarioError, match="wrist_playback"):
        load_scenario(None, wrist_playback="teleport")
