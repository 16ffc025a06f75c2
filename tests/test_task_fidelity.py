"""The paper's task as its released code defines it (docs/paper_fidelity.md): lift-test phases and
success rule, the action rule on measured joints, and the sampling distributions."""

import dataclasses

import numpy as np
import pytest
from scipy import stats

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps import dataset as dsio
from graspgf_drake.objects import ObjectLibrary, quick_object_names
from graspgf_drake.scenario import Scenario
from graspgf_drake.task.config import LiftTest, TaskConfig
from graspgf_drake.task.metrics import lift_success, task_reward
from graspgf_drake.task.sampler import EpisodeSampler, grasp_features
from graspgf_drake.task.spec import EpisodeSpec
from graspgf_drake.trajectories import load_default_patterns
from graspgf_drake.trajectories.sampling import fit_rotation_gamma, gamma_euler_orientations
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw
from systems.episode import GraspEpisode, lift_poses, lift_ticks


# --- lift test ------------------------------------------------------------------------------------
def test_lift_phases_follow_the_released_timing():
    lift, dt = LiftTest(), 1.0 / 30.0
    assert lift_ticks(dt, lift) == (15, 10, 10, 0)  # 0.5 s close ramp, 1/3 s settle, 1/3 s rise
    start = np.array([0.1, 0.2, 0.15, 1, 0, 0, 0.0])
    poses = lift_poses(start, dt, lift)
    assert len(poses) == 1 + 15 + 10 + 10
    assert np.allclose(poses[:26], start)                      # the wrist holds while closing and settling
    rise = poses[25:, 2] - start[2]
    assert np.allclose(np.diff(rise), 0.1) and rise[-1] == pytest.approx(1.0)  # 1 m at constant 3 m/s


def test_success_rule_signed_distance_and_clamped_rise():
    lift = LiftTest()
    assert lift_success(0.5, 0.01, lift)                         # held: rose, stayed with the hand
    assert not lift_success(0.5, 0.2, lift)                      # slipped: fell 20 cm behind the hand
    assert not lift_success(0.08, 0.0, lift)                     # did not rise 10 cm
    assert lift_success(0.5, -0.2, lift)                         # signed: closer to the wrist is no slip
    assert not lift_success(0.5, -0.2, dataclasses.replace(lift, distance_rule="abs"))


def test_reward_rule_success_replaces_the_rest():
    task = TaskConfig()
    assert task_reward(True, 0.9, task) == 1.0
    assert task_reward(False, 0.3, task) == pytest.approx(0.15)
    assert task_reward(False, -0.1, task) == 0.0
    assert task_reward(True, 0.3, dataclasses.replace(task, reward_rule="sum")) == pytest.approx(1.15)


@pytest.fixture(scope="module")
def quick_set(quick_grasps, object_cache):
    ds = dsio.load(quick_grasps)
    lib = ObjectLibrary(cache_dir=object_cache)
    return ds, {str(n): lib.get(str(n)) for n in ds.object_names}


def _ramp_closer(obs):
    return np.ones(len(hd.ACTUATED_JOINTS))  # close every joint as fast as the action allows


class _Close:
    def reset(self, info):
        pass

    def __call__(self, obs):
        return _ramp_closer(obs)


def test_held_object_succeeds_and_released_object_fails(quick_set):
    """The full lift test in Drake: a verified grasp lifts its object; the same wrist path with the
    fingers held open leaves the object on the table (rise ~0, distance to the wrist grows)."""
    from systems.grasp_verifier import GraspVerifier
    ds, objects = quick_set
    name = str(ds.object_names[ds.object_index[0]])
    verifier = GraspVerifier(objects[name])
    ok, (r,) = verifier.verify(ds.joints[0], ds.wrist_pos[0], ds.wrist_quat[0], trials=1)
    assert ok and r.lift_height > 0.1 and r.distance_change < 0.05
    ok, (r,) = verifier.verify(np.zeros(18), ds.wrist_pos[0], ds.wrist_quat[0], trials=1)
    assert not ok and r.lift_height < 0.05


def test_closing_ramp_adds_delta_over_the_ramp_ticks(quick_set):
    ds, objects = quick_set
    name = str(ds.object_names[ds.object_index[0]])
    sampler = EpisodeSampler(ds, {name: objects[name]}, pattern_split="test", mix=False)
    ep = GraspEpisode(Scenario(), objects[name])
    _, _, spec = sampler.sample(np.random.default_rng(0), name)
    ep.reset(spec)
    integ, ctx = ep.gd.integrator, ep.gd.integrator.GetMyMutableContextFromRoot(ep.context)
    before = integ.targets(ctx)
    integ.begin_lift(ctx, 0.1, ramp_ticks=15)
    seen = [integ.targets(ctx)]
    for _ in range(16):
        ep.simulator.AdvanceTo(ep.context.get_time() + ep.scenario.policy_dt)
        seen.append(integ.targets(ctx))
    seen = np.array(seen)
    mask = hd.LIFT_CLOSE_MASK > 0
    lim = np.clip(before + 0.1 * hd.LIFT_CLOSE_MASK, hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
    assert np.allclose(seen[-1], lim)                             # +0.1 rad on the closing joints only
    assert np.allclose(seen[:, ~mask], before[~mask])
    steps = np.diff(seen[:, mask], axis=0)
    assert np.all(steps <= 0.1 / 15 + 1e-9) and np.all(steps >= -1e-9)  # a ramp, not a step


# --- action rule ----------------------------------------------------------------------------------
def test_targets_never_run_more_than_one_action_past_the_measured_joints(quick_set):
    """In contact, with the paper's rule the targets are the measured joints + 0.05 a: pushing +1 on
    every joint for 50 ticks never puts a target more than 0.05 rad past its finger."""
    ds, objects = quick_set
    name = str(ds.object_names[ds.object_index[0]])
    sampler = EpisodeSampler(ds, {name: objects[name]}, pattern_split="test", mix=False)
    _, _, spec = sampler.sample(np.random.default_rng(1), name)
    ep = GraspEpisode(Scenario(), objects[name])
    prev = ep.reset(spec)
    gaps = []
    for _ in range(50):
        obs = ep.step(np.ones(18))
        # obs.targets were set at the previous tick from the joints measured then (prev.joints; the
        # plant's sampled output is one plant step older, so a moving finger adds a few mrad)
        gaps.append(obs.targets - prev.joints)
        prev = obs
    gaps = np.array(gaps)
    assert gaps.max() <= 0.05 + 0.01 and gaps.max() > 0.04
    old = dataclasses.replace(Scenario(), task=dataclasses.replace(TaskConfig(), action_base="target"))
    ep_old = GraspEpisode(old, objects[name])
    ep_old.reset(spec)
    for _ in range(50):
        obs = ep_old.step(np.ones(18))
    assert np.max(obs.targets - obs.joints) > 0.3  # the integrator rule winds up in contact


# --- sampling -------------------------------------------------------------------------------------
def test_placement_range_no_yaw_and_zero_initial_joints(quick_set):
    ds, objects = quick_set
    sampler = EpisodeSampler(ds, objects, pattern_split="test", mix=False)
    rng = np.random.default_rng(0)
    xy, quats = [], []
    for _ in range(40):
        name, _, spec = sampler.sample(rng)
        xy.append(spec.object_pose[:2])
        quats.append(spec.object_pose[3:])
        assert np.all(spec.initial_joints == np.clip(0.0, hd.ACTUATED_LOWER, hd.ACTUATED_UPPER))
    xy = np.array(xy)
    assert np.all(np.abs(xy) <= 0.5) and np.abs(xy).max() > 0.3  # U(-0.5, 0.5), not +-0.15
    assert np.allclose(np.abs(np.array(quats)[:, 0]), 1.0)         # the resting pose, no yaw


def test_start_rotation_is_the_gamma_fraction_of_each_euler_angle():
    patterns = load_default_patterns()
    params = fit_rotation_gamma(patterns.rotation_change)
    pooled = np.abs(patterns.rotation_change).ravel()
    assert stats.kstest(pooled, "gamma", args=params).pvalue > 1e-3   # the fit describes the data
    rng = np.random.default_rng(0)
    q_final = RollPitchYaw(0.4, -0.3, 2.5).ToQuaternion().wxyz()
    target = np.mod(RollPitchYaw(Quaternion(q_final)).vector(), 2 * np.pi)
    fracs = []
    for _ in range(300):
        qs = gamma_euler_orientations(rng, q_final, params, 51)
        start = np.mod(RollPitchYaw(Quaternion(qs[0])).vector(), 2 * np.pi)
        fracs.append(1.0 - start / target)                           # = delta / 2 pi per axis
        assert np.allclose(qs[-1], q_final)
    delta = 2 * np.pi * np.array(fracs).ravel()
    assert stats.kstest(delta, "gamma", args=params).pvalue > 1e-3   # offsets drawn from the fit
    # linear in time: the mid tick is half-way in Euler angles
    qs = gamma_euler_orientations(np.random.default_rng(3), q_final, params, 51)
    a0, a25 = (np.mod(RollPitchYaw(Quaternion(qs[k])).vector(), 2 * np.pi) for k in (0, 25))
    assert np.allclose(a25, 0.5 * (a0 + target), atol=1e-6)


def test_next_grasp_is_the_farthest_from_the_last():
    rng = np.random.default_rng(0)
    n = 5
    joints = np.tile(hd.ACTUATED_LOWER + 0.5 * (hd.ACTUATED_UPPER - hd.ACTUATED_LOWER), (n, 1))
    joints[:, 0] = np.linspace(hd.ACTUATED_LOWER[0], hd.ACTUATED_UPPER[0], n)  # grasps on a line
    ds = dsio.GraspDataset(joints=joints, wrist_pos=np.zeros((n, 3)), wrist_quat=np.tile([1.0, 0, 0, 0], (n, 1)),
                           object_index=np.zeros(n, np.int64), object_names=np.array(["cylinder_000"]),
                           object_pose=np.array([[0, 0, 0.05, 1, 0, 0, 0.0]]),
                           clouds=rng.normal(size=(1, 1024, 3)).astype(np.float32))
    f = grasp_features(ds, range(n))
    assert f.shape == (n, 25) and np.allclose(f[:, -4:], [0, 0, 0, 1])  # quaternion as x, y, z, w
    sampler = EpisodeSampler.__new__(EpisodeSampler)
    sampler.dataset, sampler.task, sampler._history, sampler._last = ds, TaskConfig(), {}, {"cylinder_000": 1}
    sampler._history["cylinder_000"] = {1}
    assert sampler.pick_grasp(rng, "cylinder_000") == 4                  # farthest from grasp 1
    assert sampler.pick_grasp(rng, "cylinder_000") == 0                  # farthest from grasp 4
    # the farthest from 0 is 4 again, already used: a random grasp and the history cleared
    g = sampler.pick_grasp(rng, "cylinder_000")
    assert sampler._history["cylinder_000"] == {g}


def test_paper_fidelity_table_names_code_that_exists():
    """docs/paper_fidelity.md cites ours as `path: Symbol[.attr]`: every one must still exist."""
    import re
    from pathlib import Path
    repo = Path(__file__).resolve().parents[1]
    text = (repo / "docs" / "paper_fidelity.md").read_text()
    refs = re.findall(r"`((?:graspgf_drake|systems)/[\w/]+\.py): ([\w.]+)", text)
    assert len(refs) >= 10
    for path, symbol in refs:
        src = (repo / path).read_text()
        head = symbol.split(".")[0]
        assert re.search(rf"^(class|def) {head}\b|^{head}\s*=|^    def {head}\b", src, re.M), f"{path}: {symbol}"
        if "." in symbol:
            assert re.search(rf"\b{symbol.split('.')[-1]}\b", src), f"{path}: {symbol}"
