"""The RL configuration's wrist path on a C++ trajectory source: same path, same outcome, no Python
system on the plant-step path (issue 12)."""

import dataclasses

import numpy as np
import pytest

from graspgf_drake.grasps import dataset as dsio
from graspgf_drake.objects import ObjectLibrary
from graspgf_drake.scenario import Scenario, ScenarioError, load_scenario
from graspgf_drake.task.sampler import EpisodeSampler
from systems.episode import GraspEpisode
from systems.policies import make_policy
from systems.station import build_station, wrist_pose_to_floating_q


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


def test_fast_yaml_is_the_paper_task_with_a_larger_step_and_a_short_lift():
    fast, paper = load_scenario("floating_wrist_fast.yaml"), load_scenario("floating_wrist.yaml")
    assert fast.friction == paper.friction and fast.policy_dt == paper.policy_dt
    assert dataclasses.replace(fast.task, lift=paper.task.lift) == paper.task
    # the short lift test: the paper's closing ramp, rise speed and success rule; shorter settle, half the rise
    short, full = fast.task.lift, paper.task.lift
    assert dataclasses.replace(short, settle_time=full.settle_time, height=full.height,
                               rise_time=full.rise_time) == full
    assert short.height / short.rise_time == pytest.approx(full.height / full.rise_time)  # 3 m/s
    assert short.settle_time < full.settle_time and short.height == 0.5
    assert fast.time_step == pytest.approx(1 / 480) and fast.wrist_playback == "joint_trajectory"
    fast240 = load_scenario("floating_wrist_fast_240.yaml")
    assert fast240.time_step == pytest.approx(1 / 240)
    assert dataclasses.replace(fast240, time_step=fast.time_step) == fast
    fast120 = load_scenario("floating_wrist_fast_120.yaml")  # the candidate: only the step differs
    assert dataclasses.replace(fast120, time_step=fast240.time_step, wrist_command_period=fast240.wrist_command_period) == fast240
    with pytest.raises(ScenarioError, match="wrist_playback"):
        load_scenario(None, wrist_playback="teleport")


def test_rl_960_yaml_is_the_accurate_step_with_only_the_outcome_neutral_levers():
    # issue 17's training configuration: the accurate plant step; only the C++ wrist path and the short
    # lift test differ from the paper's configuration (both measured outcome-neutral, docs/rollout_speed.md)
    rl960, paper, fast = (load_scenario(f) for f in ("floating_wrist_rl_960.yaml", "floating_wrist.yaml",
                                                     "floating_wrist_fast.yaml"))
    assert rl960.time_step == paper.time_step == pytest.approx(1 / 960)
    assert rl960.wrist_playback == "joint_trajectory" and rl960.task.lift == fast.task.lift
    assert dataclasses.replace(rl960, wrist_playback=paper.wrist_playback,
                               task=dataclasses.replace(rl960.task, lift=paper.task.lift)) == paper


def test_wrist_path_continues_on_the_current_yaw_branch():
    """A path that crossed yaw = pi: the next path (the lift's) starts where the wrist is, not 2 pi away."""
    st = build_station(Scenario(wrist_playback="joint_trajectory"))
    ctx = st.diagram.CreateDefaultContext()
    pc = st.plant_context(ctx)
    q_end = np.array([0.0, 0.0, 0.2, np.pi + 0.2, 0.1, 0.0])  # past +pi, as an unwrapped approach ends
    st.plant.SetPositions(pc, st.wrist_instance, q_end)
    pose = st.wrist_pose(ctx)
    assert abs(wrist_pose_to_floating_q(pose)[3] - q_end[3]) == pytest.approx(2 * np.pi, abs=1e-6)
    st.play_wrist_path(ctx, np.stack([pose, pose]), 0.0, 1 / 30)
    q_cmd = st.wrist_command.get_output_port().Eval(st.wrist_command.GetMyContextFromRoot(ctx))[:6]
    np.testing.assert_allclose(q_cmd, q_end, atol=1e-6)
