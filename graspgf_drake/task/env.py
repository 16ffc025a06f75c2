"""Gymnasium environment of the human-assisting grasping task.

Our own ``gymnasium.Env`` around :class:`~graspgf_drake.task.episode.GraspEpisode` rather than
``pydrake.gym.DrakeGymEnv``: DrakeGymEnv owns one fixed Diagram, but each object here is a
different plant (objects are free bodies with their own collision geometry), so the env keeps a
small cache of Diagrams, one per object, and resets the right one.

Observation (Dict): ``joints`` (18) and ``underactuated`` (4) normalised to (-1, 1) by their
limits; ``wrist_history`` (5, 7) world poses, oldest first; ``cloud`` (1024, 3) the object's points
in W; ``progress`` (1) = tick / 50. Action: (18,) in (-1, 1), times 0.05 rad on the joint targets.
Reward: at the last step lambda_s * success + lambda_h * object rise (paper: lambda_s = 1,
lambda_h = 0.5); a dense term can be added by wrappers (the residual policy's r_sim needs a^p).
"""

from __future__ import annotations

from collections import OrderedDict

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps.dataset import GraspDataset
from graspgf_drake.scenario import Scenario
from graspgf_drake.task.episode import HORIZON, GraspEpisode
from graspgf_drake.task.observation import Observation
from graspgf_drake.task.sampler import EpisodeSampler
from systems.finger_controller import ActionError

LAMBDA_SUCCESS = 1.0
LAMBDA_HEIGHT = 0.5


def observation_space() -> spaces.Dict:
    return spaces.Dict({
        "joints": spaces.Box(-1.0, 1.0, (18,), np.float32),
        "underactuated": spaces.Box(-1.0, 1.0, (4,), np.float32),
        "wrist_history": spaces.Box(-np.inf, np.inf, (5, 7), np.float32),
        "cloud": spaces.Box(-np.inf, np.inf, (1024, 3), np.float32),
        "progress": spaces.Box(0.0, 1.0, (1,), np.float32),
    })


def to_gym_observation(obs: Observation) -> dict:
    return {
        "joints": np.clip(obs.joints_normalised, -1, 1).astype(np.float32),
        "underactuated": np.clip(obs.underactuated_normalised, -1, 1).astype(np.float32),
        "wrist_history": obs.wrist_history.astype(np.float32),
        "cloud": obs.cloud.astype(np.float32),
        "progress": np.array([min(obs.step / HORIZON, 1.0)], np.float32),
    }


class GraspEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, dataset: GraspDataset, objects: dict, scenario: Scenario | None = None,
                 pattern_split: str = "train", mix_patterns: bool = True, xy_range: float = 0.15,
                 max_cached_diagrams: int = 8):
        super().__init__()
        self.scenario = scenario or Scenario()
        self.sampler = EpisodeSampler(dataset, objects, pattern_split=pattern_split, mix=mix_patterns,
                                      xy_range=xy_range)
        self.objects = objects
        self.observation_space = observation_space()
        self.action_space = spaces.Box(-1.0, 1.0, (len(hd.ACTUATED_JOINTS),), np.float32)
        self._episodes: OrderedDict[str, GraspEpisode] = OrderedDict()
        self._max_cached = max_cached_diagrams
        self.episode: GraspEpisode | None = None
        self.last_obs: Observation | None = None
        self.info: dict = {}

    def _episode_for(self, name: str) -> GraspEpisode:
        if name in self._episodes:
            self._episodes.move_to_end(name)
        else:
            self._episodes[name] = GraspEpisode(self.scenario, self.objects[name])
            if len(self._episodes) > self._max_cached:
                self._episodes.popitem(last=False)
        return self._episodes[name]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:  # reproducible: the grasp history restarts with the seed
            self.sampler.reset_history()
        name = (options or {}).get("object")
        name, grasp, spec = self.sampler.sample(self.np_random, name)
        self.episode = self._episode_for(name)
        self.last_obs = self.episode.reset(spec)
        self.info = {"object": name, "grasp_index": grasp, "goal_joints": spec.goal_joints}
        return to_gym_observation(self.last_obs), dict(self.info)

    def step(self, action):
        if self.episode is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=float)
        if a.shape != self.action_space.shape:
            raise ActionError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ActionError("action contains NaN or infinite values; the state was not changed")
        self.last_obs = self.episode.step(a)
        terminated = self.episode.ticks >= HORIZON
        reward = 0.0
        info = dict(self.info)
        if terminated:
            result = self.episode.lift_test()
            reward = LAMBDA_SUCCESS * float(result.success) + LAMBDA_HEIGHT * max(result.lift_height, 0.0)
            info.update(result.summary())
            info["is_success"] = result.success
        return to_gym_observation(self.last_obs), reward, terminated, False, info


def make_env_fn(dataset_path: str, object_names: list[str], cache_dir: str, seed: int, **kwargs):
    """A picklable factory for vectorised envs: each worker loads data and builds its own Diagrams."""

    def _make():
        from graspgf_drake.grasps.dataset import load
        from graspgf_drake.objects import ObjectLibrary
        lib = ObjectLibrary(cache_dir=cache_dir)
        env = GraspEnv(load(dataset_path), {n: lib.get(n) for n in object_names}, **kwargs)
        env.reset(seed=seed)
        return env

    return _make
