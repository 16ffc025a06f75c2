"""The rollout VecEnv of systems.vec_envs: a worker whose env raises stops the parent with an error.

SB3's SubprocVecEnv prints the worker's traceback and the worker exits; its parent could then wait on
the pipe for ever (a PPO run hung 27 minutes so, 2026-12-21). The checked subclass raises instead."""

from __future__ import annotations

import threading

import gymnasium as gym
import numpy as np
import pytest

from systems.vec_envs import EnvWorkerDied, make_vec_env


class RaisesOnThirdStep(gym.Env):
    """``raises``: "" (never), "plain" (the worker exits: its pipe ends), "holding" (it first starts a
    process that inherits its descriptors, so the pipe stays open after it exits: the parent's ``recv``
    would wait for ever without the check)."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, raises: str):
        self.raises, self.steps = raises, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action):
        self.steps += 1
        if self.raises and self.steps == 3:
            if self.raises == "holding":
                import os
                import subprocess
                fds = [int(f) for f in os.listdir("/proc/self/fd") if int(f) > 2]
                subprocess.Popen(["sleep", "20"], pass_fds=[f for f in fds if _is_open(f)])
            raise ValueError("a pose must be a RigidTransform or 7 finite numbers (this test's env)")
        return np.zeros(2, np.float32), 0.0, False, False, {}


def _is_open(fd: int) -> bool:
    import os
    try:
        os.fstat(fd)
        return True
    except OSError:
        return False


class Factory:
    def __init__(self, raises: str):
        self.raises = raises

    def __call__(self):
        return RaisesOnThirdStep(self.raises)


@pytest.mark.parametrize("start_method, raises", [("forkserver", "plain"), ("spawn", "plain"), ("forkserver", "holding")])
def test_a_worker_that_raises_is_an_error_in_the_parent_not_a_hang(start_method, raises):
    venv = make_vec_env([Factory(""), Factory(raises)], start_method=start_method)
    venv.poll_s = 0.2
    outcome = {}

    def run():
        try:
            venv.reset()
            for _ in range(5):
                venv.step(np.zeros((2, 1), np.float32))
            outcome["result"] = "no error"
        except Exception as e:  # noqa: BLE001 - the test reads what came out
            outcome["result"] = e

    t = threading.Thread(target=run, daemon=True)  # a hang must fail the test, not stall the suite
    t.start()
    t.join(timeout=120)
    assert not t.is_alive(), "the parent hung on the dead worker's pipe"
    err = outcome["result"]
    assert isinstance(err, EnvWorkerDied), err
    assert "rollout worker 1 (pid" in str(err) and "exited with code" in str(err)
    assert not any(p.is_alive() for p in venv.processes)  # the healthy worker is not left behind
    venv.close()  # and closing after the error is harmless


def test_the_checked_env_steps_as_sb3s():
    venv = make_vec_env([Factory(""), Factory("")])
    try:
        assert venv.reset().shape == (2, 2)
        obs, rew, done, infos = venv.step(np.zeros((2, 1), np.float32))
        assert obs.shape == (2, 2) and rew.tolist() == [0.0, 0.0] and not done.any() and len(infos) == 2
    finally:
        venv.close()
