"""The residual policy's view of a vectorised task env: one batched a^p call for all workers.

:class:`ResidualVecEnv` wraps an SB3 VecEnv of task envs (dict observations as
:func:`graspgf_drake.task.observation.to_gym_observation` makes them). Per step it

* computes a^p for all envs at once (``primitive``: a
  :class:`graspgf_drake.score.primitive.PrimitivePolicy`, cloud and wrist pose in W), or takes it
  from the workers' observations (``primitive_action``, :class:`.env_wrappers.PrimitiveObsWrapper`);
* turns the network output into the task action (:func:`.composition.compose_action`);
* pays r_sim every ``sim_every``-th tick from J_{t+1} - J_t and that tick's a^p, and at the end
  success (replacing the rest) or lambda_h * rise (:mod:`.rewards`), or the baselines' terms;
* builds the flat observation (:mod:`.observation`), the object points in the current wrist frame.

The workers' own reward is ignored (recomputed from ``info``); ``info`` gains ``primitive_action``
(for the episode's last tick) and ``is_success`` stays as the task env put it.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from graspgf_drake import hand_description as hd
from graspgf_drake.residual import rewards
from graspgf_drake.residual.composition import compose_action
from graspgf_drake.residual.config import N_ACT, ResidualConfig
from graspgf_drake.residual.observation import build_obs, draw_subset, joints_from_normalised

ACTION_BOUND = 5.0  # |a^s|, |a^r| bound of the net's action space (the composed action is clipped to 1)


class ResidualVecEnv(VecEnvWrapper):
    def __init__(self, venv: VecEnv, config: ResidualConfig, primitive=None, seed: int = 0):
        self.config = config
        if config.uses_primitive and primitive is None and "primitive_action" not in venv.observation_space.spaces:
            raise ValueError(f"mode {config.mode!r} needs the GraspGF primitive (here or in the workers)")
        self.primitive = primitive
        obs_space = gym.spaces.Box(-1.0, 1.0, (config.obs_dim,), np.float32)
        bound = ACTION_BOUND if config.uses_primitive else 1.0
        act_space = gym.spaces.Box(-bound, bound, (config.out_dim,), np.float32)
        super().__init__(venv, observation_space=obs_space, action_space=act_space)
        self.rng = np.random.default_rng(seed)
        n = venv.num_envs
        self._subset = np.zeros((n, config.network.points), dtype=np.int64)
        self._q = np.zeros((n, N_ACT))
        self._ap = np.zeros((n, N_ACT))
        self._goal = np.zeros((n, N_ACT))
        self._tick = np.zeros(n, dtype=np.int64)
        self.primitive_calls = 0

    # --- helpers ------------------------------------------------------------------------------
    def _new_episode(self, i: int, goal=None) -> None:
        self._subset[i] = draw_subset(self.rng, self._n_cloud, self.config.network.points)
        self._tick[i] = self.config.start_step  # a gated policy's workers played the ticks before it
        if goal is not None:
            self._goal[i] = goal

    def _check_start(self, obs: dict, envs) -> None:
        """New episodes must begin at the config's start tick: a gated config on workers that do not hold
        (no :class:`.env_wrappers.HoldUntilWrapper`) would pay r_sim on the wrong ticks and learn the wrong task."""
        if "progress" not in obs:
            return
        got = np.rint(np.asarray(obs["progress"], float).reshape(self.num_envs, -1)[envs, 0] * self.config.horizon)
        if np.any(got != self.config.start_step):
            raise RuntimeError(f"new episodes begin at tick {sorted(set(got.astype(int).tolist()))}, the config's "
                               f"start_step is {self.config.start_step}: wrap the workers' envs in HoldUntilWrapper")

    def _primitive(self, obs: dict) -> np.ndarray:
        if not self.config.uses_primitive:
            return np.zeros((self.num_envs, N_ACT))
        if "primitive_action" in obs:  # computed in the workers (env_wrappers.PrimitiveObsWrapper)
            return np.asarray(obs["primitive_action"], dtype=float)
        self.primitive_calls += 1
        wp = np.asarray(obs["wrist_history"], dtype=float)[:, -1]
        return np.asarray(self.primitive(joints_from_normalised(obs["joints"]), np.asarray(obs["cloud"], float),
                                         wp[:, :3], wp[:, 3:]), dtype=float).reshape(self.num_envs, N_ACT)

    def _observe(self, obs: dict) -> np.ndarray:
        self._q = joints_from_normalised(obs["joints"])
        self._ap = self._primitive(obs)
        extra = {"ppo": None, "ilad": None, "ppo_goal": hd.normalise_joints(self._goal)}.get(self.config.mode, self._ap)
        return build_obs(np.asarray(obs["joints"]), np.asarray(obs["underactuated"]), obs["wrist_history"],
                         obs["cloud"], self._subset, extra)

    def _goal_from(self, info: dict):
        g = info.get("goal_joints")
        return None if g is None else np.asarray(g, dtype=float)

    @property
    def ticks(self) -> np.ndarray:
        """(n_envs,) the tick each env's next action is for (0 at an episode's first)."""
        return self._tick.copy()

    @property
    def joints(self) -> np.ndarray:
        """(n_envs, 18) the measured joints (rad) of the current observations."""
        return self._q.copy()

    @property
    def goal_joints(self) -> np.ndarray:
        """(n_envs, 18) each env's target grasp J* (rad): privileged, for demonstrations and PPO(Goal)."""
        return self._goal.copy()

    @property
    def primitive_action(self) -> np.ndarray:
        """(n_envs, 18) a^p for the current observations (zeros for the modes without a^p)."""
        return self._ap.copy()

    # --- VecEnv API ---------------------------------------------------------------------------
    def seed(self, seed: int | None = None):
        """Seed the next reset of the workers and the point subsets: the same seed gives the same
        episodes (objects, targets, trajectories, observed points) again."""
        self.rng = np.random.default_rng(seed)
        return self.venv.seed(seed)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._n_cloud = np.asarray(obs["cloud"]).shape[1]
        infos = getattr(self.venv, "reset_infos", [{}] * self.num_envs)
        self._check_start(obs, np.arange(self.num_envs))
        for i in range(self.num_envs):
            self._new_episode(i, self._goal_from(infos[i]))
        return self._observe(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._last_out = np.asarray(actions, dtype=float)
        self.venv.step_async(compose_action(self._last_out, self._ap, self.config.mode).astype(np.float32))

    def step_wait(self):
        obs, _, dones, infos = self.venv.step_wait()
        cfg, rc = self.config, self.config.reward
        self._tick += 1
        q_next = self._q.copy()
        success = np.zeros(self.num_envs, bool)
        rise = np.zeros(self.num_envs)
        for i, info in enumerate(infos):
            src = info.get("terminal_observation") if dones[i] else None
            q_next[i] = joints_from_normalised((src if src is not None else {"joints": obs["joints"][i]})["joints"])
            if dones[i]:
                success[i] = bool(info.get("is_success", False))
                rise[i] = float(info.get("lift_height", 0.0))
        if cfg.uses_primitive:
            dense = np.where(rewards.r_sim_due(self._tick, rc.sim_every),
                             rewards.r_sim(self._ap, q_next - self._q, rc, cfg.action_scale), 0.0)
        elif cfg.fingertip_reward:
            dense = -rc.distance * np.array([float(info.get("fingertip_distance", 0.0)) for info in infos])
        else:
            dense = rewards.r_goal(q_next, self._goal, rc)
        reward = rewards.combine(dense, dones, success, rise, rc).astype(np.float32)
        for i, info in enumerate(infos):
            info["primitive_action"] = self._ap[i].copy()
            info.pop("terminal_observation", None)  # episodes end by termination only (no bootstrap)
        reset_infos = getattr(self.venv, "reset_infos", None)
        if dones.any():
            self._check_start(obs, np.flatnonzero(dones))
        for i in np.flatnonzero(dones):
            self._new_episode(i, self._goal_from(reset_infos[i]) if reset_infos else None)
        return self._observe(obs), reward, dones, infos
