"""RayVecEnv (issue 12): SubprocVecEnv's interface on Ray actors, a killed worker replaced mid-run.

One local Ray of 2 CPUs for the whole module (starting Ray costs seconds). Skipped without ray
(the optional extra: pip install '.[ray]').
"""

import shutil
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

ray = pytest.importorskip("ray", reason="ray is not installed (optional extra: pip install '.[ray]')")

from stable_baselines3.common.vec_env import VecEnv  # noqa: E402

from systems.ray_vec_env import RayVecEnv  # noqa: E402
from systems.vec_envs import make_vec_env  # noqa: E402

# the tiny env below lives in this test module, which the workers cannot import: ship it by value
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])

DEMO = Path("/work/main/data/grasps/demo.npz")
OBJECTS = Path("/work/main/.cache/objects")


class CountEnv(gym.Env):
    """obs = [tick, seed-dependent offset]; the episode ends after ``horizon`` steps (terminated)
    or is truncated at ``truncate_at``."""

    def __init__(self, horizon=4, truncate_at=None):
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = spaces.Box(-1, 1, (1,), np.float32)
        self.horizon, self.truncate_at = horizon, truncate_at
        self.t, self.offset, self.tag = 0, 0.0, "none"

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.offset = 0, float(self.np_random.integers(1000))
        return self._obs(), {"offset": self.offset}

    def _obs(self):
        return np.array([self.t, self.offset], np.float32)

    def step(self, action):
        if not np.all(np.isfinite(action)):
            raise ValueError("bad action")
        self.t += 1
        term = self.t >= self.horizon
        trunc = self.truncate_at is not None and self.t >= self.truncate_at and not term
        return self._obs(), float(action[0]), term, trunc, {}

    def add(self, a, b=0):
        return a + b + self.t


def count_env_fn(**kw):
    def _make():
        return CountEnv(**kw)
    return _make


def kill_worker(venv, i):
    """ray.kill the actor of worker i and wait until its process is gone (ray.kill is asynchronous:
    a call sent right after it may still be served)."""
    pid = venv.worker_pids()[i]
    ray.kill(venv.actors[i])
    for _ in range(300):
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            return
        if state in ("Z", "X"):
            return
        time.sleep(0.1)
    raise AssertionError(f"worker {i} (pid {pid}) still alive 30 s after ray.kill")


@pytest.fixture(scope="module")
def local_ray():
    if ray.is_initialized():
        ray.shutdown()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": str(Path(__file__).resolve().parents[1])}})
    yield
    ray.shutdown()


def test_step_reset_get_attr_and_auto_reset(local_ray):
    venv = RayVecEnv([count_env_fn(horizon=3), count_env_fn(horizon=3, truncate_at=2)])
    try:
        assert isinstance(venv, VecEnv) and venv.num_envs == 2
        venv.seed(7)
        obs = venv.reset()
        assert obs.shape == (2, 2) and np.all(obs[:, 0] == 0)
        venv.seed(7)
        np.testing.assert_array_equal(venv.reset(), obs)  # seeded resets repeat
        assert venv.get_attr("horizon") == [3, 3]
        assert venv.get_attr("tag", indices=[1]) == ["none"]
        venv.set_attr("tag", "x", indices=0)
        assert venv.get_attr("tag") == ["x", "none"]
        assert venv.env_method("add", 1, b=2) == [3, 3]
        assert venv.env_is_wrapped(gym.Wrapper) == [False, False]
        assert venv.has_attr("horizon") and not venv.has_attr("nope")

        obs, rew, done, infos = venv.step(np.array([[0.5], [0.25]], np.float32))
        np.testing.assert_array_equal(obs[:, 0], [1, 1])
        np.testing.assert_allclose(rew, [0.5, 0.25])
        assert not done.any()
        obs, rew, done, infos = venv.step(np.zeros((2, 1), np.float32))
        # worker 1 truncated at t=2: SB3 semantics, auto-reset, terminal observation kept
        assert done.tolist() == [False, True]
        assert infos[1]["TimeLimit.truncated"] is True
        assert infos[1]["terminal_observation"][0] == 2 and obs[1, 0] == 0
        obs, rew, done, infos = venv.step(np.zeros((2, 1), np.float32))
        assert done.tolist() == [True, False]  # worker 0 terminated at t=3
        assert infos[0]["TimeLimit.truncated"] is False and infos[0]["terminal_observation"][0] == 3
        assert "worker_restarted" not in infos[0]
    finally:
        venv.close()
    assert venv.closed


def test_killed_worker_is_replaced_and_stepping_continues(local_ray):
    venv = RayVecEnv([count_env_fn(horizon=50), count_env_fn(horizon=50)])
    try:
        venv.reset()
        venv.set_attr("tag", "kept")
        for _ in range(3):
            venv.step(np.zeros((2, 1), np.float32))
        pids = venv.worker_pids()
        old = venv.actors[1]
        kill_worker(venv, 1)  # the worker dies mid-episode
        with pytest.warns(RuntimeWarning, match="worker 1 died"):
            obs, rew, done, infos = venv.step(np.zeros((2, 1), np.float32))
        assert done.tolist() == [False, True]
        assert infos[1]["worker_restarted"] is True and infos[1]["TimeLimit.truncated"] is True
        assert infos[1]["terminal_observation"][0] == 3  # the last observation received from it
        assert obs[0, 0] == 4 and obs[1, 0] == 0  # worker 0 untouched; worker 1 in a new episode
        assert venv.actors[1] is not old and venv.restarts == [0, 1]
        new_pids = venv.worker_pids()
        assert new_pids[0] == pids[0] and new_pids[1] != pids[1]
        assert venv.get_attr("tag") == ["kept", "kept"]  # set_attr replayed on the new actor
        for k in range(2):
            obs, rew, done, infos = venv.step(np.zeros((2, 1), np.float32))
        assert obs[:, 0].tolist() == [6, 2] and not done.any()

        # a death noticed outside a step (get_attr) is reported at the next step
        kill_worker(venv, 0)
        with pytest.warns(RuntimeWarning, match="worker 0 died"):
            assert venv.get_attr("horizon") == [50, 50]
        obs, rew, done, infos = venv.step(np.zeros((2, 1), np.float32))
        assert done.tolist() == [True, False] and infos[0]["worker_restarted"] is True
        assert infos[0]["terminal_observation"][0] == 6 and obs[0, 0] == 0 and obs[1, 0] == 3

        # an error of the env's own code is no death: it reaches the caller, nothing is replaced
        with pytest.raises(ValueError, match="bad action"):
            venv.step(np.full((2, 1), np.nan, np.float32))
        assert venv.restarts == [1, 1]
    finally:
        venv.close()


def test_make_vec_env_backends(local_ray):
    from stable_baselines3.common.vec_env import SubprocVecEnv
    with pytest.raises(ValueError, match="backend"):
        make_vec_env([count_env_fn()], backend="mpi")
    venv = make_vec_env([count_env_fn()], backend="ray")
    try:
        assert isinstance(venv, RayVecEnv) and venv.reset().shape == (1, 2)
    finally:
        venv.close()
    venv = make_vec_env([count_env_fn()], backend="subproc")
    try:
        assert isinstance(venv, SubprocVecEnv)
    finally:
        venv.close()


def test_local_ray_started_and_shut_down_by_the_vec_env():
    if ray.is_initialized():
        ray.shutdown()
    venv = RayVecEnv([count_env_fn(), count_env_fn()])
    try:
        assert ray.is_initialized() and ray.cluster_resources()["CPU"] <= 2
        assert venv.reset().shape == (2, 2)
    finally:
        venv.close()
    assert not ray.is_initialized()


def _copy_demo(dst: Path, tries: int = 30) -> Path:
    """Copy the demo grasp set; another job may be rewriting it (atomically) at this moment."""
    for _ in range(tries):
        try:
            shutil.copy(DEMO, dst)
            return dst
        except FileNotFoundError:
            time.sleep(1.0)
    pytest.skip(f"{DEMO} is missing (being regenerated?)")


@pytest.mark.skipif(not DEMO.parent.exists() or not OBJECTS.exists(),
                    reason="needs the demo grasp set and the built object cache of /work/main")
def test_grasp_env_episode_on_ray_workers(local_ray, tmp_path):
    from graspgf_drake.grasps.dataset import load
    from systems.grasp_env import make_env_fn
    grasps = _copy_demo(tmp_path / "demo.npz")
    cache = tmp_path / "objects"
    names = [str(n) for n in load(grasps).object_names]
    for n in names:  # the object cache is content-addressed: a copy of the built folders is enough
        if not (OBJECTS / n / "meta.json").exists():
            pytest.skip(f"object {n} of the demo set is not built in {OBJECTS}")
        shutil.copytree(OBJECTS / n, cache / n)
    fns = [make_env_fn(str(grasps), names, str(cache), seed=i, pattern_split="test", mix_patterns=False)
           for i in range(2)]
    venv = RayVecEnv(fns)
    try:
        obs = venv.reset()
        assert obs["cloud"].shape == (2, 1024, 3) and obs["joints"].shape == (2, 18)
        horizon = venv.get_attr("task")[0].horizon
        for k in range(horizon):
            if k == 2:
                kill_worker(venv, 0)  # a Drake worker dies mid-episode: rebuilt from the same factory
                with pytest.warns(RuntimeWarning, match="worker 0 died"):
                    obs, rew, done, infos = venv.step(np.zeros((2, 18), np.float32))
                assert done.tolist() == [True, False] and infos[0]["worker_restarted"]
                assert infos[0]["terminal_observation"]["cloud"].shape == (1024, 3)
                continue
            obs, rew, done, infos = venv.step(np.zeros((2, 18), np.float32))
        # worker 1 ran the whole episode with its lift test; worker 0's new episode is 3 ticks short of its end
        assert done.tolist() == [False, True]
        assert "is_success" in infos[1] and "terminal_observation" in infos[1]
        assert venv.restarts == [1, 0]
    finally:
        venv.close()
