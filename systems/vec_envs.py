"""One place to build the rollout VecEnv: local subprocesses or Ray actors (issue 12).

    from systems.vec_envs import make_vec_env, add_vec_env_arguments
    add_vec_env_arguments(parser)              # --vec-env {subproc,ray} --ray-address ADDR
    venv = make_vec_env(fns, backend=args.vec_env, ray_address=args.ray_address)

``backend="subproc"``: Stable-Baselines3's ``SubprocVecEnv`` (``start_method="spawn"``: Drake and
torch in the parent make fork unsafe). ``backend="ray"``: :class:`systems.ray_vec_env.RayVecEnv`, a
local Ray unless ``ray_address`` names a cluster (``"auto"``, ``"ray://head:10001"``). Giving a
``ray_address`` with the default backend selects Ray. Both take the same picklable env factories
(``systems.grasp_env.make_env_fn``).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

import gymnasium as gym

BACKENDS = ("subproc", "ray")


def make_vec_env(env_fns: Sequence[Callable[[], gym.Env]], backend: str = "subproc",
                 ray_address: str | None = None, start_method: str = "spawn", **ray_kwargs):
    """A ``SubprocVecEnv`` or a ``RayVecEnv`` of the same factories.

    ``ray_kwargs`` go to ``RayVecEnv`` (``num_cpus_per_worker``, ``runtime_env``, ``max_restarts``...).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if ray_address is not None and backend == "subproc":
        backend = "ray"
    if backend == "ray":
        from systems.ray_vec_env import RayVecEnv
        return RayVecEnv(list(env_fns), address=ray_address, **ray_kwargs)
    if ray_kwargs:
        raise TypeError(f"options {sorted(ray_kwargs)} apply to the ray backend only")
    from stable_baselines3.common.vec_env import SubprocVecEnv
    return SubprocVecEnv(list(env_fns), start_method=start_method)


def add_vec_env_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``--vec-env`` and ``--ray-address``, for the trainer and the evaluation."""
    parser.add_argument("--vec-env", choices=BACKENDS, default="subproc",
                        help="rollout workers: local subprocesses or Ray actors (pip install '.[ray]')")
    parser.add_argument("--ray-address", default=None,
                        help="join this Ray cluster ('auto', 'ray://head:10001'); implies --vec-env ray. "
                             "Without it --vec-env ray starts a local Ray")
    return parser
