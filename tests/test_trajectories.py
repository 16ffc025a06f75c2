"""Human-like wrist patterns, trajectory sampling and the Drake wrist source."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from graspgf_drake.trajectories import quaternion as quat
from graspgf_drake.trajectories.patterns import (
    DEFAULT_PATTERN_FILE,
    NUM_TICKS,
    PatternSet,
    generate_patterns,
    load_default_patterns,
    normalised_jerk,
    pattern_statistics,
    peak_speed_time,
)
from graspgf_drake.trajectories.sampling import (
    initial_orientation,
    lift_trajectory,
    sample_wrist_trajectory,
)
from systems.wrist_trajectory_source import WristTrajectorySource

JERK_BOUND = 600.0  # dimensionless jerk; minimum-jerk over the window is ~17-19


@pytest.fixture(scope="module")
def pattern_set() -> PatternSet:
    return generate_patterns(n=200, n_train=150, seed=0)


@pytest.fixture(scope="module")
def all_patterns(pattern_set) -> np.ndarray:
    return np.concatenate([pattern_set.train, pattern_set.test])


def _grasp(rng):
    """Fingers pointing down with a random tilt/yaw; fingertips 0.12 m along the fingers."""
    from pydrake.math import RollPitchYaw, RotationMatrix

    R = RotationMatrix(RollPitchYaw(np.pi - rng.uniform(0, 0.8), rng.uniform(-0.3, 0.3),
                                    rng.uniform(-np.pi, np.pi)))
    tips = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 0.05])
    wrist = tips - R.matrix() @ np.array([0.0, -0.03, 0.12])
    return np.concatenate([wrist, R.ToQuaternion().wxyz()]), tips


# ------------------------------------------------------------------------------- patterns


def test_generation_is_deterministic_by_seed(pattern_set):
    again = generate_patterns(n=200, n_train=150, seed=0)
    np.testing.assert_array_equal(again.train, pattern_set.train)
    np.testing.assert_array_equal(again.test, pattern_set.test)
    np.testing.assert_array_equal(again.rotation_change, pattern_set.rotation_change)
    other = generate_patterns(n=200, n_train=150, seed=1)
    assert not np.allclose(other.train, pattern_set.train)


def test_shapes_and_boundary_values(pattern_set, all_patterns):
    assert pattern_set.train.shape == (150, NUM_TICKS, 3)
    assert pattern_set.test.shape == (50, NUM_TICKS, 3)
    assert pattern_set.rotation_change.shape == (200, 3)
    assert np.all(all_patterns[:, 0, :] == 0.0)
    assert np.all(all_patterns[:, -1, :] == 1.0)
    # Mostly inside [0, 1]: any overshoot or lateral bump is small.
    assert all_patterns.min() > -0.15 and all_patterns.max() < 1.15


def test_speed_has_single_dominant_bell(all_patterns):
    peaks = np.array([peak_speed_time(p) for p in all_patterns])
    assert np.mean((peaks > 0.2) & (peaks < 0.8)) >= 0.95
    for p in all_patterns:
        speed = np.linalg.norm(np.diff(p, axis=0), axis=1)
        top = speed.max()
        # A dominant bell: speed near zero at both ends, and anything after the main peak that
        # rises again (a corrective sub-movement) stays well below it.
        assert speed[0] < 0.1 * top and speed[-1] < 0.1 * top
        k = int(np.argmax(speed))
        after = speed[k:]
        valley = np.minimum.accumulate(after)
        assert np.max(after - valley) < 0.7 * top


def test_patterns_are_smooth_and_jerk_check_can_fail(all_patterns):
    jerks = np.array([normalised_jerk(p) for p in all_patterns])
    assert jerks.max() < JERK_BOUND
    noisy = all_patterns[0].copy()
    noisy[1:-1] += np.random.default_rng(0).normal(0.0, 0.01, noisy[1:-1].shape)
    assert normalised_jerk(noisy) > JERK_BOUND


def test_patterns_are_diverse_and_human_like(all_patterns):
    stats = pattern_statistics(all_patterns)
    assert 0.3 < stats["peak_speed_time_mean"] < 0.5  # reaching peaks before mid-movement
    assert stats["peak_speed_time_std"] > 0.04
    assert 0.05 < stats["fraction_overshoot_gt_1pct"] < 0.6
    assert stats["overshoot_max"] < 0.15


def test_rotation_change_distribution(pattern_set):
    deg = np.rad2deg(np.abs(pattern_set.rotation_change))
    assert np.mean((deg >= 10) & (deg <= 60)) > 0.8
    assert deg.max() <= 90.0 + 1e-9
    assert 0.3 < np.mean(pattern_set.rotation_change > 0) < 0.7


def test_train_and_test_disjoint(pattern_set):
    train = pattern_set.train.reshape(len(pattern_set.train), -1)
    test = pattern_set.test.reshape(len(pattern_set.test), -1)
    dist = np.linalg.norm(train[:, None, :] - test[None, :, :], axis=2)
    assert dist.min() > 1e-6


def test_save_load_roundtrip(pattern_set, tmp_path):
    path = pattern_set.save(tmp_path / "p.npz")
    loaded = PatternSet.load(path)
    np.testing.assert_array_equal(loaded.train, pattern_set.train)
    np.testing.assert_array_equal(loaded.test, pattern_set.test)
    np.testing.assert_array_equal(loaded.rotation_change, pattern_set.rotation_change)
    assert loaded.seed == 0


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("train", np.zeros((150, 51, 2)), "'train'"),
        ("test", np.full((50, 51, 3), np.nan), "'test'"),
        ("rotation_change", np.zeros((200, 4)), "'rotation_change'"),
        ("format_version", np.int64(99), "'format_version'"),
    ],
)
def test_corrupt_file_names_the_field(pattern_set, tmp_path, field, value, message):
    fields = dict(format_version=np.int64(1), seed=np.int64(0), train=pattern_set.train,
                  test=pattern_set.test, rotation_change=pattern_set.rotation_change)
    fields[field] = value
    path = tmp_path / "bad.npz"
    np.savez(path, **fields)
    with pytest.raises(ValueError, match=message):
        PatternSet.load(path)


def test_missing_field_and_garbage_file(pattern_set, tmp_path):
    path = tmp_path / "missing.npz"
    np.savez(path, format_version=np.int64(1), seed=np.int64(0), train=pattern_set.train,
             test=pattern_set.test)
    with pytest.raises(ValueError, match="rotation_change"):
        PatternSet.load(path)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="not a readable"):
        PatternSet.load(garbage)


def test_stored_default_file_matches_generator(pattern_set):
    assert DEFAULT_PATTERN_FILE.is_file(), "regenerate with python -m graspgf_drake.trajectories generate"
    stored = load_default_patterns()
    # To the last few ulps, not bit for bit: numpy's vectorised sin/cos take other code paths on
    # other CPUs (seen: 920 of 22 950 entries 1 ulp apart on another machine, same numpy 2.4.6).
    np.testing.assert_allclose(stored.train, pattern_set.train, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(stored.test, pattern_set.test, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------------------- sampling


def test_sampled_trajectories_meet_the_contract(pattern_set):
    rng = np.random.default_rng(3)
    for mix in (True, False):
        for _ in range(40):
            final, tips = _grasp(rng)
            traj = sample_wrist_trajectory(rng, final, tips, pattern_set.train,
                                           pattern_set.rotation_change, mix=mix)
            assert traj.shape == (NUM_TICKS, 7)
            np.testing.assert_array_equal(traj[-1], final)
            offset = traj[0, :3] - final[:3]
            assert 0.15 - 1e-9 <= np.linalg.norm(offset) <= 0.2 + 1e-9
            back = (final[:3] - tips) / np.linalg.norm(final[:3] - tips)
            angle = np.rad2deg(np.arccos(np.clip(offset @ back / np.linalg.norm(offset), -1, 1)))
            assert angle <= 20.0 + 1e-6
            assert traj[0, 2] >= 0.05 - 1e-12
            np.testing.assert_allclose(np.linalg.norm(traj[:, 3:], axis=1), 1.0, atol=1e-12)
            # The wrist turns smoothly: no jump larger than a few degrees per tick.
            assert np.rad2deg(quat.angle_between(traj[1:, 3:], traj[:-1, 3:])).max() < 10.0


def test_unmixed_path_follows_a_stored_pattern(pattern_set):
    rng = np.random.default_rng(5)
    final, tips = _grasp(rng)
    traj = sample_wrist_trajectory(rng, final, tips, pattern_set.test, pattern_set.rotation_change,
                                   mix=False)
    disp = final[:3] - traj[0, :3]
    recovered = (traj[:, :3] - traj[0, :3]) / disp
    errors = np.abs(pattern_set.test - recovered[None]).max(axis=(1, 2))
    assert errors.min() < 1e-9


def test_start_stays_above_the_table_for_low_grasps(pattern_set):
    rng = np.random.default_rng(7)
    final = np.array([0.0, 0.0, 0.06, 1.0, 0.0, 0.0, 0.0])  # fingers up; wrist low
    tips = final[:3] + np.array([0.1, 0.0, -0.01])  # approach direction slightly downward
    for _ in range(30):
        traj = sample_wrist_trajectory(rng, final, tips, pattern_set.train,
                                       pattern_set.rotation_change)
        assert traj[0, 2] >= 0.05 - 1e-12
        assert traj[:, 2].min() >= 0.03 - 1e-12
    # Approach from straight below: no direction in the cone is high enough, the start is clamped.
    tips = final[:3] + np.array([0.0, 0.0, 0.1])
    traj = sample_wrist_trajectory(rng, final, tips, pattern_set.train, pattern_set.rotation_change)
    assert traj[0, 2] == pytest.approx(0.05)
    np.testing.assert_array_equal(traj[-1], final)


def test_initial_orientation_follows_the_paper_offset():
    from pydrake.math import RollPitchYaw

    rpy = np.array([2.0, 0.4, -1.0])
    q_f = RollPitchYaw(rpy).ToQuaternion().wxyz()
    delta = np.deg2rad([40.0, -30.0, 20.0])
    q_0 = initial_orientation(q_f, delta)
    expected = np.abs(rpy) * delta / (2 * np.pi)
    q_off = quat.multiply(quat.conjugate(q_0), q_f)  # R_W0^T R_WF = R_off
    np.testing.assert_allclose(RollPitchYaw(quat_to_drake(q_off)).vector(), expected, atol=1e-9)
    q_full = initial_orientation(q_f, delta, rotation_fraction=1.0)
    assert quat.angle_between(q_full, q_f) > quat.angle_between(q_0, q_f)


def quat_to_drake(q):
    from pydrake.common.eigen_geometry import Quaternion

    return Quaternion(q / np.linalg.norm(q))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(final_wrist_pose=np.zeros(6)), "final_wrist_pose must have shape"),
        (dict(final_wrist_pose=np.array([0, 0, 0.1, 2.0, 0, 0, 0])), "unit"),
        (dict(fingertip_centre_W=np.array([0, np.inf, 0])), "fingertip_centre_W must be finite"),
        (dict(patterns=np.zeros((4, 51, 2))), "patterns must have shape"),
        (dict(rotation_change=np.zeros((4, 2))), "rotation_change must have shape"),
    ],
)
def test_sampling_validates_inputs(pattern_set, kwargs, message):
    args = dict(final_wrist_pose=np.array([0, 0, 0.2, 1.0, 0, 0, 0]),
                fingertip_centre_W=np.array([0, 0, 0.3]), patterns=pattern_set.train,
                rotation_change=pattern_set.rotation_change)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        sample_wrist_trajectory(np.random.default_rng(0), **args)


def test_lift_trajectory():
    final = np.array([0.1, 0.2, 0.15, 0.0, 1.0, 0.0, 0.0])
    lift = lift_trajectory(final, lift_height=0.2, duration=1.0, dt=0.025)
    assert lift.shape == (41, 7)
    np.testing.assert_array_equal(lift[0], final)
    np.testing.assert_allclose(lift[-1, :3], final[:3] + [0, 0, 0.2])
    assert np.all(np.diff(lift[:, 2]) >= 0.0)
    np.testing.assert_array_equal(lift[:, 3:], np.tile(final[3:], (41, 1)))
    with pytest.raises(ValueError, match="lift_height"):
        lift_trajectory(final, lift_height=-1.0)


# ------------------------------------------------------------------------------- LeafSystem


@pytest.fixture(scope="module")
def episode(pattern_set):
    rng = np.random.default_rng(11)
    final, tips = _grasp(rng)
    return sample_wrist_trajectory(rng, final, tips, pattern_set.train, pattern_set.rotation_change)


def _diagram():
    builder = DiagramBuilder()
    source = builder.AddSystem(WristTrajectorySource(policy_dt=0.025, history=5))
    for name in ("wrist_pose", "wrist_velocity", "wrist_history"):
        builder.ExportOutput(source.GetOutputPort(name), name)
    return builder.Build(), source


def test_source_matches_ticks_and_interpolates(episode):
    diagram, source = _diagram()
    context = diagram.CreateDefaultContext()
    source.set_trajectory(context, episode, start_time=0.0)
    pose_port = diagram.GetOutputPort("wrist_pose")
    for k in (0, 1, 7, 25, 50):
        context.SetTime(k * 0.025)
        np.testing.assert_allclose(pose_port.Eval(context), episode[k], atol=1e-12)
    context.SetTime(10.5 * 0.025)
    mid = pose_port.Eval(context)
    np.testing.assert_allclose(mid[:3], 0.5 * (episode[10, :3] + episode[11, :3]), atol=1e-12)
    np.testing.assert_allclose(quat.angle_between(mid[3:], episode[10, 3:]),
                               quat.angle_between(mid[3:], episode[11, 3:]), atol=1e-9)
    context.SetTime(5.0)  # held after the end
    np.testing.assert_allclose(pose_port.Eval(context), episode[-1], atol=1e-12)
    np.testing.assert_array_equal(diagram.GetOutputPort("wrist_velocity").Eval(context), 0.0)


def test_source_velocity_is_consistent_with_interpolation(episode):
    diagram, source = _diagram()
    context = diagram.CreateDefaultContext()
    source.set_trajectory(context, episode)
    pose_port = diagram.GetOutputPort("wrist_pose")
    t, h = 12.3 * 0.025, 1e-6
    context.SetTime(t)
    p0 = pose_port.Eval(context).copy()
    vel = diagram.GetOutputPort("wrist_velocity").Eval(context).copy()
    context.SetTime(t + h)
    p1 = pose_port.Eval(context).copy()
    np.testing.assert_allclose(vel[3:], (p1[:3] - p0[:3]) / h, rtol=1e-5, atol=1e-6)
    dq = quat.multiply(p1[3:], quat.conjugate(p0[3:]))
    dq *= np.sign(dq[0])
    np.testing.assert_allclose(vel[:3], 2.0 * dq[1:] / h, rtol=1e-4, atol=1e-5)


def test_source_history_in_simulator(episode):
    diagram, source = _diagram()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    source.set_trajectory(context, episode)
    history_port = diagram.GetOutputPort("wrist_history")
    np.testing.assert_array_equal(history_port.Eval(context).reshape(5, 7),
                                  np.tile(episode[0], (5, 1)))
    for k in (1, 2, 3, 7, 8):
        simulator.AdvanceTo(k * 0.025)
        idx = np.clip(np.arange(k - 4, k + 1), 0, None)
        np.testing.assert_array_equal(history_port.Eval(context).reshape(5, 7), episode[idx])
    simulator.AdvanceTo(8.5 * 0.025)  # between ticks: still the last five ticks at or before now
    np.testing.assert_array_equal(history_port.Eval(context).reshape(5, 7), episode[4:9])


def test_source_set_trajectory_per_episode_and_validation(episode):
    diagram, source = _diagram()
    context = diagram.CreateDefaultContext()
    context.SetTime(0.0)
    np.testing.assert_array_equal(diagram.GetOutputPort("wrist_pose").Eval(context),
                                  [0, 0, 0, 1, 0, 0, 0])
    own = source.GetMyMutableContextFromRoot(context)
    source.set_trajectory(own, episode[::-1], start_time=1.0)  # a new episode, delayed start
    context.SetTime(1.0 + 2 * 0.025)
    np.testing.assert_allclose(diagram.GetOutputPort("wrist_pose").Eval(context), episode[-3],
                               atol=1e-12)
    context.SetTime(0.5)  # before the start: held at the first pose
    np.testing.assert_allclose(diagram.GetOutputPort("wrist_pose").Eval(context), episode[-1],
                               atol=1e-12)
    with pytest.raises(ValueError, match="K >= 2"):
        source.set_trajectory(context, episode[:1])
    bad = episode.copy()
    bad[3, 3:] *= 1.1
    with pytest.raises(ValueError, match="row 3"):
        source.set_trajectory(context, bad)
    with pytest.raises(ValueError, match="history"):
        WristTrajectorySource(history=0)
