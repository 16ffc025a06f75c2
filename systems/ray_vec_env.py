"""A vectorised env whose workers are Ray actors (issue 12, "Ray, for users who outgrow one machine").

:class:`RayVecEnv` has the interface of Stable-Baselines3's ``SubprocVecEnv`` (it is a ``VecEnv``:
``reset``, ``step_async``/``step_wait``, ``close``, ``get_attr``, ``set_attr``, ``env_method``,
``env_is_wrapped``, ``seed``) and the same auto-reset semantics (``info["terminal_observation"]``,
``info["TimeLimit.truncated"]``), so a trainer or an evaluation that takes a VecEnv runs its rollouts
on a Ray cluster unchanged. Pick the backend with :func:`systems.vec_envs.make_vec_env`.

Each actor builds its env from a picklable factory (``systems.grasp_env.make_env_fn`` is one: the
worker loads the grasp file and builds its own Drake Diagrams; Drake objects do not pickle).

A worker that dies (``ray.exceptions.RayActorError``: killed, node lost, out of memory) is replaced
by a new actor built from the same factory, reset with a fresh seed; the episode it was running is
reported as truncated (``done=True``, ``info["TimeLimit.truncated"]=True``,
``info["worker_restarted"]=True``, ``info["terminal_observation"]`` = the last observation the
driver received from it), and the run goes on. Values given with ``set_attr`` are replayed on the new
actor. Exceptions raised by the env's own code (``RayTaskError``) are not deaths: they propagate.

Ray: ``address=None`` starts a local Ray (``include_dashboard=False``, ``log_to_driver=False``,
``num_cpus`` = the workers' need, at most the machine's cores) unless one is already initialised in
this process; ``address="auto"`` or ``"ray://host:10001"`` / ``"host:6379"`` joins a cluster. On a
cluster the workers need this project importable: install it in the nodes' image, or pass
``runtime_env={"working_dir": ".", ...}``. Locally the driver's project root is put on the workers'
``PYTHONPATH`` so that they import the same checkout as the driver. Ray starts its workers at
niceness 15 (``RAY_worker_niceness``, read by the raylet): on a machine shared with other jobs they
yield the CPU to them; export ``RAY_worker_niceness=0`` before Ray starts to run them like
subprocesses.
"""

from __future__ import annotations

import math
import os
import secrets
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn
from stable_baselines3.common.vec_env.subproc_vec_env import _stack_obs

try:  # optional extra: pip install graspgf-drake[ray]
    import ray
    from ray.exceptions import GetTimeoutError, RayActorError
except ImportError:  # pragma: no cover - exercised only without ray
    ray = None


class _EnvWorker:
    """The actor's body: one env, the SubprocVecEnv worker's commands as methods."""

    def __init__(self, env_fn: Callable[[], gym.Env]):
        from stable_baselines3.common.vec_env.patch_gym import _patch_env
        self.env = _patch_env(env_fn())

    def spaces(self):
        return self.env.observation_space, self.env.action_space

    def pid(self) -> int:
        return os.getpid()

    def reset(self, seed: int | None, options: dict | None):
        kw = {"options": options} if options else {}
        return self.env.reset(seed=seed, **kw)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        done = terminated or truncated
        info["TimeLimit.truncated"] = truncated and not terminated
        reset_info: dict = {}
        if done:
            info["terminal_observation"] = obs
            obs, reset_info = self.env.reset()
        return obs, reward, done, info, reset_info

    def render(self):
        return self.env.render()

    def get_attr(self, name: str):
        return self.env.get_wrapper_attr(name)

    def has_attr(self, name: str) -> bool:
        try:
            self.env.get_wrapper_attr(name)
            return True
        except AttributeError:
            return False

    def set_attr(self, name: str, value: Any) -> None:
        setattr(self.env, name, value)

    def env_method(self, name: str, args: tuple, kwargs: dict):
        return self.env.get_wrapper_attr(name)(*args, **kwargs)

    def is_wrapped(self, wrapper_class: type) -> bool:
        from stable_baselines3.common.env_util import is_wrapped
        return is_wrapped(self.env, wrapper_class)

    def close(self) -> None:
        self.env.close()


def _project_root() -> str:
    """The folder holding the ``systems`` package the driver imported (this checkout)."""
    return str(Path(__file__).resolve().parents[1])


def init_ray(address: str | None, num_cpus: int, runtime_env: dict | None = None, **ray_init_kwargs) -> None:
    """``ray.init`` as this project's Ray users need it: a local Ray of ``num_cpus`` CPUs (at most the
    machine's cores) whose workers import this checkout (``PYTHONPATH``), or the cluster at ``address``
    ('auto' or host:port) with the caller's ``runtime_env``. No dashboard, worker logs not streamed."""
    if ray is None:
        raise ImportError("Ray is not installed: pip install 'graspgf-drake[ray]' (ray==2.61.0)")
    kw: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False)
    if address is None:
        kw["num_cpus"] = max(1, min(os.cpu_count() or 1, int(num_cpus)))
        if runtime_env is None:
            path = os.pathsep.join(p for p in (_project_root(), os.environ.get("PYTHONPATH")) if p)
            runtime_env = {"env_vars": {"PYTHONPATH": path}}
    else:
        kw["address"] = address
    if runtime_env is not None:
        kw["runtime_env"] = runtime_env
    kw.update(ray_init_kwargs)
    ray.init(**kw)


class RayVecEnv(VecEnv):
    """SubprocVecEnv's interface with one Ray actor per env.

    :param env_fns: picklable env factories, one per worker (kept to rebuild a worker that dies).
    :param address: None: a local Ray (or the one already initialised here); "auto" or an address:
        join that cluster.
    :param num_cpus_per_worker: CPUs each actor reserves (may be fractional).
    :param runtime_env: Ray runtime_env for the job (default local: this checkout on PYTHONPATH).
    :param max_restarts: replacements allowed per worker before the VecEnv gives up (raises).
    :param start_timeout_s: how long to wait for the actors to build their envs (a cluster without
        free CPUs would otherwise wait forever).
    :param ray_init_kwargs: more ``ray.init`` arguments (e.g. ``num_cpus``, ``object_store_memory``).
    """

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], address: str | None = None,
                 num_cpus_per_worker: float = 1, runtime_env: dict | None = None, max_restarts: int = 20,
                 start_timeout_s: float = 600.0, ray_init_kwargs: dict | None = None):
        if ray is None:
            raise ImportError("RayVecEnv needs ray: pip install 'graspgf-drake[ray]' (ray==2.61.0)")
        self.env_fns = list(env_fns)
        n = len(self.env_fns)
        if n == 0:
            raise ValueError("RayVecEnv needs at least one env factory")
        self.waiting = False
        self.closed = False
        self._owns_ray = False
        cpus = float(num_cpus_per_worker)
        if not ray.is_initialized():
            # bounded: the workers' need, at most the machine's cores (Ray's default is all cores)
            init_ray(address, math.ceil(n * cpus), runtime_env, **(ray_init_kwargs or {}))
            self._owns_ray = True
        elif address is not None:
            warnings.warn("Ray is already initialised in this process; RayVecEnv uses it and ignores "
                          f"address={address!r}", stacklevel=2)
        total = float(ray.cluster_resources().get("CPU", 0))
        if address is None and n * cpus > total > 0:  # local: scale the reservation so all actors fit
            cpus = total / n
        self.num_cpus_per_worker = cpus
        self._actor_cls = ray.remote(num_cpus=cpus, max_restarts=0, max_task_retries=0)(_EnvWorker)
        self.max_restarts = int(max_restarts)
        self.start_timeout_s = float(start_timeout_s)
        self.restarts = [0] * n
        self._restart_entropy = secrets.randbits(63)
        self._set_attrs: list[dict[str, Any]] = [{} for _ in range(n)]
        self._pending: set[int] = set()  # replaced outside step: report the restart at the next step
        self._restarted: dict[int, tuple[Any, dict]] = {}  # their new episodes' (obs, reset_info)
        self._futures: list | None = None
        self.actors = [self._actor_cls.remote(fn) for fn in self.env_fns]
        try:
            observation_space, action_space = ray.get(self.actors[0].spaces.remote(), timeout=self.start_timeout_s)
            ray.get([a.pid.remote() for a in self.actors], timeout=self.start_timeout_s)
        except (GetTimeoutError, RayActorError):  # a factory that fails, or no free CPUs
            self._kill_all()
            if self._owns_ray:
                ray.shutdown()
            raise
        self._last_obs: list[Any] = [None] * n
        super().__init__(n, observation_space, action_space)

    # -------------------------------------------------------------------------------- restarts
    def _fresh_seed(self, i: int) -> int:
        ss = np.random.SeedSequence([self._restart_entropy, i, self.restarts[i]])
        return int(ss.generate_state(1, np.uint32)[0])

    def _replace(self, i: int, err: BaseException) -> tuple[Any, dict]:
        """Build worker i anew from its factory and reset it with a fresh seed."""
        while True:
            self.restarts[i] += 1
            if self.restarts[i] > self.max_restarts:
                raise RuntimeError(f"RayVecEnv worker {i} died {self.restarts[i]} times "
                                   f"(max_restarts={self.max_restarts}); last error: {err}") from err
            warnings.warn(f"RayVecEnv worker {i} died ({type(err).__name__}); replacing it "
                          f"(restart {self.restarts[i]})", RuntimeWarning, stacklevel=3)
            try:
                ray.kill(self.actors[i], no_restart=True)
            except Exception:  # already gone
                pass
            self.actors[i] = self._actor_cls.remote(self.env_fns[i])
            try:
                for name, value in self._set_attrs[i].items():
                    ray.get(self.actors[i].set_attr.remote(name, value), timeout=self.start_timeout_s)
                obs, info = ray.get(self.actors[i].reset.remote(self._fresh_seed(i), None),
                                    timeout=self.start_timeout_s)
                return obs, info
            except RayActorError as e:  # the new one died too: try again
                err = e

    def _replace_between_steps(self, i: int, err: BaseException) -> None:
        """Worker i died in a call other than step: replace it now, report the lost episode at the
        next step (its action is not sent; the step returns done with the new episode's first obs)."""
        self._restarted[i] = self._replace(i, err)
        self._pending.add(i)

    def _gather(self, method: str, indices: VecEnvIndices, *args) -> list[Any]:
        idx = list(self._get_indices(indices))
        futures = [getattr(self.actors[i], method).remote(*args) for i in idx]
        out = []
        for i, f in zip(idx, futures):
            try:
                out.append(ray.get(f))
            except RayActorError as e:
                self._replace_between_steps(i, e)
                out.append(ray.get(getattr(self.actors[i], method).remote(*args)))
        return out

    # -------------------------------------------------------------------------------- VecEnv API
    def reset(self) -> VecEnvObs:
        self._check_open()
        futures = [a.reset.remote(self._seeds[i], self._options[i]) for i, a in enumerate(self.actors)]
        obs, infos = [], []
        for i, f in enumerate(futures):
            try:
                o, info = ray.get(f)
            except RayActorError as e:
                o, info = self._replace(i, e)
                info = {**info, "worker_restarted": True}
            obs.append(o)
            infos.append(info)
        self._pending.clear()  # a reset starts every episode anew: nothing to report
        self._restarted.clear()
        self._last_obs = obs
        self.reset_infos = infos
        self._reset_seeds()
        self._reset_options()
        return _stack_obs(obs, self.observation_space)

    def step_async(self, actions: np.ndarray) -> None:
        self._check_open()
        self._futures = [None if i in self._pending else a.step.remote(actions[i])
                         for i, a in enumerate(self.actors)]
        self.waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        futures, self._futures = self._futures, None
        self.waiting = False
        if futures is None:
            raise RuntimeError("step_wait() without step_async()")
        results = []
        for i, f in enumerate(futures):
            if f is not None:
                try:
                    results.append(ray.get(f))
                    continue
                except RayActorError as e:
                    obs, reset_info = self._replace(i, e)
            else:  # replaced outside a step: its new episode's first observation is ready
                obs, reset_info = self._restarted.pop(i)
                self._pending.discard(i)
            # the lost episode ends on the last observation the driver received from it
            info = {"TimeLimit.truncated": True, "worker_restarted": True,
                    "terminal_observation": self._last_obs[i]}
            results.append((obs, 0.0, True, info, reset_info))
        obs, rews, dones, infos, reset_infos = zip(*results, strict=True)
        self._last_obs = list(obs)
        self.reset_infos = list(reset_infos)
        return _stack_obs(list(obs), self.observation_space), np.stack(rews), np.stack(dones), list(infos)

    def close(self) -> None:
        if self.closed:
            return
        if self.waiting and self._futures is not None:
            for f in self._futures:
                if f is not None:
                    try:
                        ray.get(f)
                    except Exception:
                        pass
        self.waiting = False
        closing = []
        for a in self.actors:
            try:
                closing.append(a.close.remote())
            except Exception:
                pass
        if closing:
            ray.wait(closing, num_returns=len(closing), timeout=30)
        self._kill_all()
        if self._owns_ray and ray.is_initialized():
            ray.shutdown()
        self.closed = True

    def _kill_all(self) -> None:
        for a in getattr(self, "actors", []):
            try:
                ray.kill(a, no_restart=True)
            except Exception:
                pass

    def _check_open(self) -> None:
        if self.closed:
            raise RuntimeError("RayVecEnv is closed")

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            warnings.warn(f"The render mode is {self.render_mode}, but this method assumes it is `rgb_array` "
                          "to obtain images.")
            return [None for _ in self.actors]
        return self._gather("render", None)

    def has_attr(self, attr_name: str) -> bool:
        return all(self._gather("has_attr", None, attr_name))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._gather("get_attr", indices, attr_name)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for i in self._get_indices(indices):
            self._set_attrs[i][attr_name] = value
        self._gather("set_attr", indices, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return self._gather("env_method", indices, method_name, method_args, method_kwargs)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._gather("is_wrapped", indices, wrapper_class)

    def worker_pids(self) -> list[int]:
        """The actors' process ids (for tests and monitoring)."""
        return self._gather("pid", None)


__all__ = ["RayVecEnv"]
