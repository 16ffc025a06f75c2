"""The gymnasium task environment: API conformance, seeding, bad actions, vectorised workers."""

import numpy as np
import pytest

from graspgf_drake.grasps import dataset as dsio
from graspgf_drake.objects import ObjectLibrary
from systems.grasp_env import GraspEnv, make_env_fn
from graspgf_drake.task.scripted import power_grasp_posture
from graspgf_drake.task.action import ActionError

OBJ = "cylinder_000"


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return ObjectLibrary(cache_dir=tmp_path_factory.mktemp("objects"))


@pytest.fixture(scope="module")
def grasp_file(lib, tmp_path_factory):
    """A hand-made (unverified) grasp set: two side grasps of the cylinder. Enough to drive the env."""
    obj = lib.get(OBJ)
    q = np.array([0.5, 0.5, -0.5, 0.5])
    ds = dsio.GraspDataset(
        joints=np.stack([power_grasp_posture(), power_grasp_posture(0.8)]),
        wrist_pos=np.array([[-0.085, -0.055, 0.0], [-0.085, -0.055, 0.02]]), wrist_quat=np.stack([q, q]),
        object_index=np.zeros(2, np.int64), object_names=np.array([OBJ]),
        object_pose=np.array([[0, 0, obj.rest_height, 1, 0, 0, 0]]), clouds=obj.cloud[None])
    return dsio.save(ds, tmp_path_factory.mktemp("grasps") / "g.npz")


@pytest.fixture(scope="module")
def env(lib, grasp_file):
    return GraspEnv(dsio.load(grasp_file), {OBJ: lib.get(OBJ)})


def test_check_env(env):
    from stable_baselines3.common.env_checker import check_env
    check_env(env, warn=True, skip_render_check=True)


def _rollout(env, seed, steps=8):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(1)
    out = [obs["joints"].copy()]
    for _ in range(steps):
        obs, *_ = env.step(rng.uniform(-1, 1, 18).astype(np.float32))
        out.append(obs["joints"].copy())
    return np.array(out), obs["wrist_history"].copy(), info


def test_reset_with_seed_is_reproducible(env):
    a, ha, ia = _rollout(env, 7)
    b, hb, ib = _rollout(env, 7)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ha, hb)
    assert ia["grasp_index"] == ib["grasp_index"]
    c, hc, _ = _rollout(env, 8)
    assert not np.array_equal(hc, ha)


def test_observation_layout(env):
    obs, info = env.reset(seed=0)
    assert obs["cloud"].shape == (1024, 3) and obs["wrist_history"].shape == (5, 7)
    assert np.all(np.abs(obs["joints"]) <= 1) and obs["progress"][0] == 0.0
    # The episode's last wrist pose is the grasp (moved with the object): graspable by construction.
    assert info["object"] == OBJ


def test_full_episode_terminates_with_metrics(env):
    env.reset(seed=3)
    for k in range(50):
        obs, reward, terminated, truncated, info = env.step(np.zeros(18, np.float32))
        assert terminated == (k == 49) and not truncated
    assert "success" in info and "translation_cm" in info and np.isfinite(info["posture"])
    assert reward == pytest.approx(float(info["success"]) + 0.5 * max(info["lift_height"], 0.0))


def test_bad_actions_raise_and_do_not_change_state(env):
    env.reset(seed=0)
    env.step(np.full(18, 0.5, np.float32))
    before = env.episode.observation()
    with pytest.raises(ActionError, match="shape"):
        env.step(np.zeros(17))
    bad = np.zeros(18)
    bad[3] = np.nan
    with pytest.raises(ActionError, match="NaN"):
        env.step(bad)
    after = env.episode.observation()
    np.testing.assert_array_equal(before.targets, after.targets)
    assert env.episode.ticks == 1


def test_vectorised_workers_are_deterministic(lib, grasp_file):
    from gymnasium.vector import AsyncVectorEnv
    fns = [make_env_fn(str(grasp_file), [OBJ], str(lib.cache_dir), seed=100 + i) for i in range(2)]
    venv = AsyncVectorEnv(fns, context="spawn")
    try:
        o1, _ = venv.reset(seed=[5, 6])
        for _ in range(3):
            o1, *_ = venv.step(np.zeros((2, 18), np.float32))
        o2, _ = venv.reset(seed=[5, 6])
        for _ in range(3):
            o2, *_ = venv.step(np.zeros((2, 18), np.float32))
        np.testing.assert_array_equal(o1["wrist_history"], o2["wrist_history"])
        assert not np.array_equal(o1["wrist_history"][0], o1["wrist_history"][1])
    finally:
        venv.close()


def test_a_diverged_plant_ends_the_episode_as_a_counted_failure(env, monkeypatch):
    """Drake refusing a non-finite pose mid-episode ends that episode (no success, reward 0, the
    last good observation, the error in info) instead of killing a training worker; reset works."""
    obs, info = env.reset(seed=3)

    def diverge(action=None):
        raise RuntimeError("SceneGraph encountered a non-finite value (e.g., NaN or infinity) on a pose input port")

    monkeypatch.setattr(env.episode, "step", diverge)
    obs2, reward, terminated, truncated, info2 = env.step(np.zeros(18, np.float32))
    assert terminated and reward == 0.0 and not info2["is_success"]
    assert "non-finite" in info2["simulation_failed"] and info2["simulation_failures"] >= 1
    np.testing.assert_array_equal(obs2["joints"], obs["joints"])
    monkeypatch.undo()
    env.reset(seed=4)
    assert env.step(np.zeros(18, np.float32))[2] is False


class _LastUpdateGoesNaN:
    """The episode's Simulator, whose last discrete update of each advance leaves the object's pose NaN:
    what happened in the run (the object, fallen off the table, far from any contact; Drake checks poses
    only when the next step queries them, so the advance returned without a word). MultibodyPlant
    refuses NaN through SetPositions, so the raw discrete state is written, as the update would."""

    def __init__(self, episode):
        from pydrake.multibody.tree import BodyIndex
        self.simulator, st = episode.simulator, episode.gd.station
        self.state = st.plant_context(episode.context).get_mutable_discrete_state_vector()
        self.index = st.plant.get_body(BodyIndex(st.object_body_index)).floating_positions_start()

    def AdvanceTo(self, t):
        self.simulator.AdvanceTo(t)
        self.state.SetAtIndex(self.index, np.nan)


def test_an_object_gone_nan_without_drake_throwing_ends_the_episode_and_the_wrapper_keeps_going(env, monkeypatch):
    """A PPO run died (2026-12-21) when an object integrated to NaN silently and the fingertip-distance
    wrapper then read its pose: the episode now checks the state after each advance, the env ends the
    episode as a counted failure, and the wrapper keeps the last finite distance."""
    from graspgf_drake.residual.env_wrappers import TaskInfoWrapper

    wrapped = TaskInfoWrapper(env, fingertip_distance=True)
    _, info0 = wrapped.reset(seed=5)
    before = wrapped.step(np.zeros(18, np.float32))[4]["fingertip_distance"]
    assert np.isfinite(before) and before == pytest.approx(info0["fingertip_distance"], abs=0.05)
    monkeypatch.setattr(env.episode, "simulator", _LastUpdateGoesNaN(env.episode))
    failures = env.simulation_failures
    _, reward, terminated, _, info = wrapped.step(np.zeros(18, np.float32))
    assert terminated and reward == 0.0 and not info["is_success"] and env.simulation_failures == failures + 1
    assert info["fingertip_distance"] == before
    assert info["simulation_failed"].startswith("SimulationDiverged: the plant diverged: 1 of its ")
    assert "(the object) at t = 0.0667 s, tick 2, object 'cylinder_000'" in info["simulation_failed"]
    monkeypatch.undo()
    wrapped.reset(seed=6)  # the reset restores the Diagram's state
    assert wrapped.step(np.zeros(18, np.float32))[2] is False
