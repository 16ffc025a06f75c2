"""The lift test's phases come from the config: the paper's full test, or a short one for RL (issue 12)."""

import dataclasses

import numpy as np
import pytest

from graspgf_drake.grasps import dataset as dsio
from graspgf_drake.objects import ObjectLibrary
from graspgf_drake.scenario import Scenario, load_scenario
from graspgf_drake.task.config import LiftTest
from graspgf_drake.task.sampler import EpisodeSampler
from systems.episode import GraspEpisode, lift_poses, lift_ticks
from systems.policies import make_policy

FAST = Scenario(wrist_playback="joint_trajectory", time_step=1 / 480, wrist_command_period=1 / 240)


def test_lift_phases_and_wrist_path_come_from_the_config():
    dt = 1 / 30
    assert lift_ticks(dt, LiftTest()) == (15, 10, 10, 0)  # the paper's: 0.5 s, 1/3 s, 1 m in 1/3 s
    short = LiftTest(close_time=0.2, settle_time=0.1, height=0.3, rise_time=0.1, hold_time=1 / 30)
    assert lift_ticks(dt, short) == (6, 3, 3, 1)
    start = np.array([0.1, -0.2, 0.3, 1.0, 0.0, 0.0, 0.0])
    poses = lift_poses(start, dt, short)
    assert len(poses) == 1 + 6 + 3 + 3 + 1
    np.testing.assert_allclose(poses[:10], np.repeat(start[None], 10, axis=0))  # holds while closing, settling
    np.testing.assert_allclose(poses[-2:, 2], start[2] + 0.3)  # risen by height, then held
    assert np.allclose(np.diff(poses[9:-1, 2]), 0.1)  # 3 m/s, as the paper's rise
    # the paper's full test stays the evaluation scenario's
    assert load_scenario("floating_wrist.yaml").task.lift == LiftTest()


@pytest.fixture(scope="module")
def episode(object_cache):
    ds = dsio.load("datasets/grasps/train.npz")
    name = "cylinder_000"
    obj = ObjectLibrary(cache_dir=object_cache).get(name)
    sc = dataclasses.replace(FAST, task=dataclasses.replace(FAST.task, horizon=2))
    sampler = EpisodeSampler(ds, {name: obj}, pattern_split="test", mix=False, task=sc.task)
    _, _, spec = sampler.sample(np.random.default_rng(0), name)
    return GraspEpisode(sc, obj, policy=make_policy("scripted", None, close_steps=1, task=sc.task)), spec


def test_lift_test_runs_the_phases_it_is_given(episode):
    ep, spec = episode
    short = LiftTest(close_time=0.1, settle_time=1 / 30, height=0.2, rise_time=1 / 15)
    dt = ep.scenario.policy_dt
    ep.reset(spec)
    ep.run()  # 2 ticks, then the scenario's own (full) lift test
    assert ep.context.get_time() == pytest.approx((2 + sum(lift_ticks(dt, LiftTest()))) * dt)
    ep.reset(spec)
    for _ in range(2):
        ep.step()
    wrist_z = ep.gd.station.wrist_pose(ep.context)[2]
    ep.lift_test(lift=short)
    assert ep.context.get_time() == pytest.approx((2 + sum(lift_ticks(dt, short))) * dt)
    assert ep.gd.station.wrist_pose(ep.context)[2] - wrist_z == pytest.approx(0.2, abs=0.03)
