"""One place to build the rollout VecEnv: local subprocesses or Ray actors (issue 12).

    from systems.vec_envs import make_vec_env, add_vec_env_arguments
    add_vec_env_arguments(parser)              # --vec-env {subproc,ray} --ray-address ADDR
    venv = make_vec_env(fns, backend=args.vec_env, ray_address=args.ray_address)

``backend="subproc"``: Stable-Baselines3's ``SubprocVecEnv`` (``start_method="spawn"``: Drake and
torch in the parent make fork unsafe), as :class:`CheckedSubprocVecEnv`: a worker whose env raised
is an error in the parent (SB3's parent waits on its pipe forever). ``backend="ray"``: :class:`systems.ray_vec_env.RayVecEnv`, a
local Ray unless ``ray_address`` names a cluster (``"auto"``, ``"ray://head:10001"``). Giving a
``ray_address`` with the default backend selects Ray. Both take the same picklable env factories
(``systems.grasp_env.make_env_fn``).
"""

from __future__ import annotations

import argparse
import functools
from collections.abc import Callable, Sequence

import gymnasium as gym

BACKENDS = ("subproc", "ray")


class EnvWorkerDied(RuntimeError):
    """A rollout worker process exited while the parent waited for its reply (its env raised: the
    worker printed the traceback above and exited)."""


@functools.cache
def _checked_subproc_class():  # one class, built on first use (SB3 is imported only then)
    from stable_baselines3.common.vec_env import SubprocVecEnv

    class CheckedSubprocVecEnv(SubprocVecEnv):
        """SB3's ``SubprocVecEnv``; before reading the workers' replies to a step it waits until each
        pipe has data *or* its process has exited, and raises :class:`EnvWorkerDied` for the latter.

        Why: when an env raises in a worker, SB3's worker prints the traceback and exits, and the
        parent's ``recv`` on that pipe can block for ever (seen with ``forkserver``: a PPO run hung
        27 minutes after its worker died, 2026-12-21). A run that stops with an error can be resumed
        from its last checkpoint; a hung one is only noticed by someone looking.
        """

        poll_s = 2.0

        def _died(self, i: int) -> EnvWorkerDied:
            p = self.processes[i]
            p.join(timeout=5)
            for q in self.processes:  # the env cannot go on: no worker is left behind, and close() has nothing to wait on
                if q.is_alive():
                    q.terminate()
                    q.join(timeout=5)
            self.waiting, self.closed = False, True
            return EnvWorkerDied(f"rollout worker {i} (pid {p.pid}) exited with code {p.exitcode} while the parent "
                                 "waited for its step: its env raised (the worker's traceback is printed above)")

        def _await_replies(self) -> None:
            from multiprocessing.connection import wait
            waiting = dict(enumerate(self.remotes))
            while waiting:
                ready = set(wait(list(waiting.values()), timeout=self.poll_s))
                for i in list(waiting):
                    if waiting[i] in ready:
                        del waiting[i]
                    elif not self.processes[i].is_alive():
                        raise self._died(i)

        def step_wait(self):
            self._await_replies()
            try:
                return super().step_wait()
            except (EOFError, ConnectionError) as e:  # the pipe of a worker that exited
                for p in self.processes:
                    p.join(timeout=1)
                dead = [i for i, p in enumerate(self.processes) if not p.is_alive()] or [0]
                raise self._died(dead[0]) from e

    return CheckedSubprocVecEnv


def checked_subproc_vec_env(env_fns: Sequence[Callable[[], gym.Env]], start_method: str = "spawn"):
    """A :class:`CheckedSubprocVecEnv` of the factories."""
    return _checked_subproc_class()(list(env_fns), start_method=start_method)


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
    return checked_subproc_vec_env(env_fns, start_method=start_method)


def add_vec_env_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``--vec-env`` and ``--ray-address``, for the trainer and the evaluation."""
    parser.add_argument("--vec-env", choices=BACKENDS, default="subproc",
                        help="rollout workers: local subprocesses or Ray actors (pip install '.[ray]')")
    parser.add_argument("--ray-address", default=None,
                        help="join this Ray cluster ('auto', 'ray://head:10001'); implies --vec-env ray. "
                             "Without it --vec-env ray starts a local Ray")
    return parser
