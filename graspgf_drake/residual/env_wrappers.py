"""Worker-side gymnasium wrapper around the task env (:class:`systems.grasp_env.GraspEnv`, by duck
typing: this library layer does not import ``systems``).

:class:`TaskInfoWrapper` adds what the baselines' dense rewards need to ``info`` on every step:
``fingertip_distance`` (mean over the 5 fingertips of the distance to the nearest point of the
object cloud moved with the object, m). Off by default (it costs a forward-kinematics call).

:class:`HoldUntilWrapper` plays an episode's first ``start_step`` ticks with a zero action inside ``reset``: a
fixed "when" (:attr:`graspgf_drake.residual.config.ResidualConfig.start_step`), so the agent decides only the
ticks after it and PPO gets no samples whose action changes nothing.
"""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np

from graspgf_drake.poses import as_rigid_transform


class TaskInfoWrapper(gym.Wrapper):
    def __init__(self, env: gym.Env, fingertip_distance: bool = False):
        super().__init__(env)
        self.fingertip_distance = fingertip_distance
        self._fk = None
        self._cloud_O = None
        self._last_distance = 0.0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if self.fingertip_distance:
            ep = self.env.unwrapped.episode
            X_WO = as_rigid_transform(ep._object_pose())
            self._cloud_O = X_WO.inverse().multiply(np.asarray(ep.spec.cloud, float).T).T
            self._last_distance = self._distance()
            info["fingertip_distance"] = self._last_distance
        return obs, info

    def _distance(self) -> float:
        from graspgf_drake.hand_fk import HandFK
        from graspgf_drake.residual.rewards import fingertip_distance
        if self._fk is None:
            self._fk = HandFK()
        env = self.env.unwrapped
        ep, o = env.episode, env.last_obs
        tips = self._fk.fingertips(o.wrist_pose, o.joints)
        pts = as_rigid_transform(ep._object_pose()).multiply(self._cloud_O[::8].T).T
        return float(fingertip_distance(tips[None], pts[None])[0])

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.fingertip_distance:
            # a diverged plant (the env's simulation_failed) has no object pose to measure: its last one stands
            if "simulation_failed" not in info:
                self._last_distance = self._distance()
            info["fingertip_distance"] = self._last_distance
        return obs, reward, terminated, truncated, info


class PrimitiveObsWrapper(gym.Wrapper):
    """Computes a^p in the worker (batch 1, TorchScript) and adds it to the observation as
    ``primitive_action`` (18): the alternative to batching a^p in the main process
    (:class:`graspgf_drake.residual.vec_env.ResidualVecEnv` uses it when present), for many fast
    workers where one serial batched call would make the main process the bottleneck."""

    def __init__(self, env: gym.Env, checkpoint: str):
        super().__init__(env)
        from graspgf_drake.score.checkpoint import load_score_model
        from graspgf_drake.score.primitive import PrimitivePolicy
        model, _ = load_score_model(checkpoint, device="cpu")
        self.primitive = PrimitivePolicy(model, jit=True)
        spaces = dict(env.observation_space.spaces)
        spaces["primitive_action"] = gym.spaces.Box(-1.0, 1.0, (18,), np.float32)
        self.observation_space = gym.spaces.Dict(spaces)

    def _add(self, obs: dict) -> dict:
        o = self.env.unwrapped.last_obs  # radians and W, as the task env built them
        a = self.primitive(o.joints, o.cloud, o.wrist_pose[:3], o.wrist_pose[3:])
        return dict(obs, primitive_action=np.asarray(a, dtype=np.float32).reshape(-1))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._add(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._add(obs), reward, terminated, truncated, info


class HoldUntilWrapper(gym.Wrapper):
    """``reset`` returns the observation at tick ``start_step``, the ticks before it played with a zero action
    (the fingers held at their targets, as ``primitive_timed`` does before its gate). An episode that ends
    during them (the plant diverged: the task env's ``simulation_failed``) is replaced by a new one, at most
    ``max_retries`` times, and counted in ``held_failures``."""

    def __init__(self, env: gym.Env, start_step: int, max_retries: int = 10):
        super().__init__(env)
        horizon = env.unwrapped.task.horizon
        if not 0 <= start_step < horizon:
            raise ValueError(f"start_step {start_step}: expected a tick in [0, horizon {horizon})")
        self.start_step, self.max_retries = int(start_step), int(max_retries)
        self.held_failures = 0

    def reset(self, **kwargs):
        zero = np.zeros(self.env.action_space.shape, dtype=np.float32)
        for _ in range(self.max_retries + 1):
            obs, info = self.env.reset(**kwargs)
            kwargs.pop("seed", None)  # a retry draws the next episode, not the same one again
            for _ in range(self.start_step):
                obs, _, terminated, truncated, step_info = self.env.step(zero)
                if terminated or truncated:  # replaced, not hidden: the training log shows the worker's stderr
                    self.held_failures += 1
                    print(f"HoldUntilWrapper: an episode ended before tick {self.start_step} "
                          f"({step_info.get('simulation_failed', 'no reason given')}); replaced by a new one "
                          f"({self.held_failures} so far)", file=sys.stderr)
                    break
            else:
                return obs, info
        raise RuntimeError(f"HoldUntilWrapper: {self.max_retries + 1} episodes in a row ended before tick "
                           f"{self.start_step} ({step_info.get('simulation_failed', 'no reason given')})")
