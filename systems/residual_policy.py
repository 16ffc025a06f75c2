"""The trained residual policy (GraspGF's full method, or a learned baseline) as a finger policy.

:class:`ResidualPolicy` carries the GraspGF primitive as its ``primitive`` attribute (residual
modes), so :func:`systems.policy_system.add_policy` adds the
:class:`~systems.policy_system.GraspGFPrimitive` system and feeds a^p into the policy's
``primitive_action`` port, once per tick; the policy then builds the same observation vector as
training (:func:`graspgf_drake.residual.observation.build_obs`), runs the actor (mean action) and
composes a = clip(a^p * a^s + a^r, -1, 1) (:func:`graspgf_drake.residual.composition.compose_action`).
The baselines (``ppo``, ``ppo_goal``) have no primitive; ``ppo_goal`` reads J* from the reset info.

Outside a Diagram (``obs.primitive_action`` is None) it computes a^p itself.

Before ``start_step`` (the checkpoint's :attr:`ResidualConfig.start_step`, or one given: ``residual_timed``
runs a full-method actor with the time-gated primitive's gate) the action is 0 and the actor is not run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from graspgf_drake import hand_description as hd
from graspgf_drake.residual.composition import compose_action
from graspgf_drake.residual.config import N_ACT, ResidualConfig
from graspgf_drake.model_paths import LEARNED_CHECKPOINTS, PRIMITIVE_CHECKPOINT
from graspgf_drake.residual.observation import build_obs, draw_subset
from graspgf_drake.residual.sb3_policy import load_actor, make_policy, traced_actor
from graspgf_drake.task.observation import Observation

DEFAULT_RESIDUAL = LEARNED_CHECKPOINTS["residual"]  # the full method docs/results.md reports
DEFAULT_PRIMITIVE = PRIMITIVE_CHECKPOINT


def primitive_of(residual_checkpoint: str | Path) -> Path:
    """The primitive a residual checkpoint was trained on: ``primitive.pt`` beside it (the trainer
    copies its --checkpoint there), else the committed default. A residual learned on one a^p is
    not meant for another's, so a retrained default primitive does not change a trained residual."""
    beside = Path(residual_checkpoint).with_name("primitive.pt")
    return beside if beside.is_file() else DEFAULT_PRIMITIVE


class ResidualPolicy:
    def __init__(self, policy, config: ResidualConfig, primitive=None, seed: int = 0, jit: bool = True,
                 start_step: int | None = None):
        if config.uses_primitive and primitive is None:
            raise ValueError(f"a {config.mode!r} residual policy needs the GraspGF primitive")
        self.start_step = config.start_step if start_step is None else int(start_step)
        if not 0 <= self.start_step < config.horizon:
            raise ValueError(f"start_step {self.start_step}: expected a tick in [0, horizon {config.horizon})")
        self.policy = policy.eval()
        # batch-1 actor: a frozen trace (the weights are fixed; build a new ResidualPolicy after training)
        self._actor = traced_actor(self.policy, config.obs_dim) if jit else None
        self.config = config
        self.primitive = primitive if config.uses_primitive else None
        self.rng = np.random.default_rng(seed)
        self._subset = None
        self._goal = None

    @classmethod
    def from_checkpoint(cls, path: str | Path = DEFAULT_RESIDUAL, primitive_checkpoint: str | Path | None = None,
                        seed: int = 0, start_step: int | None = None) -> "ResidualPolicy":
        """``primitive_checkpoint`` default: :func:`primitive_of` ``path``; ``start_step`` default: the checkpoint's."""
        policy, cfg, _ = load_actor(path)
        prim = primitive_checkpoint or primitive_of(path)
        return cls(policy, cfg, _load_primitive(prim) if cfg.uses_primitive else None, seed=seed, start_step=start_step)

    @classmethod
    def at_initialisation(cls, config: ResidualConfig | None = None, primitive_checkpoint=DEFAULT_PRIMITIVE,
                          seed: int = 0) -> "ResidualPolicy":
        """An untrained policy (a^s = 1, a^r = 0: it reproduces a^p)."""
        cfg = config or ResidualConfig()
        return cls(make_policy(cfg), cfg, _load_primitive(primitive_checkpoint) if cfg.uses_primitive else None,
                   seed=seed)

    def reset(self, info: dict) -> None:
        n = len(info["cloud"]) if "cloud" in info else 1024
        self._subset = draw_subset(self.rng, n, self.config.network.points)[None]
        g = info.get("goal_joints")
        self._goal = None if g is None else np.asarray(g, dtype=float)

    def primitive_action(self, obs: Observation) -> np.ndarray:
        if obs.primitive_action is not None:  # from the GraspGFPrimitive system's port
            return np.asarray(obs.primitive_action, dtype=float)
        a = self.primitive(obs.joints, obs.cloud, obs.wrist_pose[:3], obs.wrist_pose[3:])
        return np.asarray(a, dtype=float).reshape(-1)

    def __call__(self, obs: Observation) -> np.ndarray:
        if self._subset is None:
            self.reset({"cloud": obs.cloud})
        if obs.step < self.start_step:  # a fixed "when": the fingers hold their targets
            return np.zeros(N_ACT)
        ap = self.primitive_action(obs) if self.config.uses_primitive else None
        if self.config.mode == "ppo_goal":
            if self._goal is None:
                raise ValueError("ppo_goal needs the grasp's joints: reset(info) with 'goal_joints'")
            extra = hd.normalise_joints(self._goal)[None]
        else:
            extra = None if ap is None else ap[None]
        x = build_obs(obs.joints_normalised[None], obs.underactuated_normalised[None], obs.wrist_history[None],
                      obs.cloud[None], self._subset, extra)
        with torch.inference_mode():
            xt = torch.from_numpy(x)
            out = (self._actor(xt) if self._actor is not None else self.policy.mean_action(xt))[0].numpy()
        return compose_action(out, ap, self.config.mode)


def _load_primitive(path):
    from graspgf_drake.score.checkpoint import load_score_model
    from graspgf_drake.score.primitive import PrimitivePolicy
    model, _ = load_score_model(path, device="cpu")
    return PrimitivePolicy(model, jit=True)
