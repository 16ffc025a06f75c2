"""Gymnasium environment of the human-assisting grasping task.

Our own ``gymnasium.Env`` around :class:`~systems.episode.GraspEpisode` rather than
``pydrake.gym.DrakeGymEnv``: DrakeGymEnv owns one fixed Diagram, but each object here is a
different plant (objects are free bodies with their own collision geometry), so the env keeps a
small cache of Diagrams, one per object, and resets the right one.

Observation (Dict): ``joints`` (18) and ``underactuated`` (4) normalised to (-1, 1) by their
limits; ``wrist_history`` (5, 7) world poses, oldest first; ``cloud`` (1024, 3) the object's points
in W; ``progress`` (1) = tick / horizon (:func:`graspgf_drake.task.observation.to_gym_observation`).
Action: (18,) in (-1, 1), times the task's action scale on the joint targets. Reward: at the last step
lambda_s * success + lambda_h * object rise (``scenario.task``); a dense term can be added by wrappers
(the residual policy's r_sim needs a^p).
"""

from __future__ import annotations

from collections import OrderedDict

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps.dataset import GraspDataset
from graspgf_drake.scenario import Scenario
from graspgf_drake.task.action import ActionError
from graspgf_drake.task.metrics import task_reward
from graspgf_drake.task.observation import Observation, observation_space, to_gym_observation
from graspgf_drake.task.sampler import EpisodeSampler
from systems.episode import GraspEpisode


class GraspEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, dataset: GraspDataset, objects: dict, scenario: Scenario | None = None,
                 pattern_split: str = "train", mix_patterns: bool = True, max_cached_diagrams: int = 8):
        super().__init__()
        self.scenario = scenario or Scenario()
        self.task = self.scenario.task
        self.sampler = EpisodeSampler(dataset, objects, pattern_split=pattern_split, mix=mix_patterns,
                                      task=self.task)
        self.objects = objects
        self.observation_space = observation_space()
        self.action_space = spaces.Box(-1.0, 1.0, (len(hd.ACTUATED_JOINTS),), np.float32)
        self._episodes: OrderedDict[str, GraspEpisode] = OrderedDict()
        self._max_cached = max_cached_diagrams
        self.episode: GraspEpisode | None = None
        self.last_obs: Observation | None = None
        self.info: dict = {}
        self.simulation_failures = 0  # episodes ended because the plant diverged (see step)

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
        return to_gym_observation(self.last_obs, self.task.horizon), dict(self.info)

    def step(self, action):
        if self.episode is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=float)
        if a.shape != self.action_space.shape:
            raise ActionError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ActionError("action contains NaN or infinite values; the state was not changed")
        info = dict(self.info)
        try:
            self.last_obs = self.episode.step(a)
            terminated = self.episode.ticks >= self.task.horizon
            reward = 0.0
            if terminated:
                result = self.episode.lift_test()
                reward = task_reward(result.success, result.lift_height, self.task)
                info.update(result.summary())
                info["is_success"] = result.success
        except RuntimeError as e:
            # The plant diverged (the station's SimulationDiverged, or Drake refusing a non-finite pose):
            # end the episode as a failure with the last good observation; reset() restores the
            # Diagram's state. Counted, not hidden.
            self.simulation_failures += 1
            info.update(is_success=False, simulation_failed=f"{type(e).__name__}: {e}"[:300],
                        simulation_failures=self.simulation_failures)
            return to_gym_observation(self.last_obs, self.task.horizon), 0.0, True, False, info
        return to_gym_observation(self.last_obs, self.task.horizon), reward, terminated, False, info


def make_env_fn(dataset_path: str, object_names: list[str], cache_dir: str, seed: int,
                library: dict | None = None, **kwargs):
    """A picklable factory for vectorised envs: each worker loads data and builds its own Diagrams.

    ``library``: ObjectLibrary arguments (e.g. ``ObjectLibrary(..., folders=[DIR]).config()``, or
    ``{"folders": [DIR], "units": "mm"}``) for objects of your own meshes; ``cache_dir`` wins."""

    def _make():
        from graspgf_drake.grasps.dataset import load
        from graspgf_drake.objects import ObjectLibrary
        lib = ObjectLibrary(**{**(library or {}), "cache_dir": cache_dir})
        env = GraspEnv(load(dataset_path), {n: lib.get(n) for n in object_names}, **kwargs)
        env.reset(seed=seed)
        return env

    return _make
