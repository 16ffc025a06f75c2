"""The residual network as a Stable-Baselines3 ``ActorCriticPolicy``.

The features extractor is the shared PointNet (its output: the point feature next to the state),
the mlp extractor holds the actor and critic branches (:mod:`.network`); SB3 adds the last layers
(``action_net``: 36 or 18, ``value_net``: 1) and the state-independent log-std (``log_std_init``,
log 0.8: a standard deviation of 0.8).

Initialisation at the primitive (``ResidualConfig.init_at_primitive``, default on): ``action_net``
gets zero weights and the bias (1, ..., 1, 0, ..., 0), so the mean action is a^s = 1, a^r = 0 for
every input: the policy's mean *is* a^p from the first update (the paper initialises plainly: the
mean output is near 0, i.e. a ~ 0 at the start, and the policy first has to learn to follow a^p).
Exploration noise (std 0.8) is still added around that mean. The baselines keep SB3's plain init.
"""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from graspgf_drake.residual.config import N_ACT, ResidualConfig
from graspgf_drake.residual.network import Branch, PointNetEncoder, split_obs


class PointFeatures(BaseFeaturesExtractor):
    """obs (B, state + 3P) -> (B, C + state): the max-pooled point feature, then the state."""

    def __init__(self, observation_space: gym.spaces.Box, config: ResidualConfig):
        enc = PointNetEncoder(config.network.channels)
        super().__init__(observation_space, enc.out_dim + config.state_dim)
        self.encoder = enc
        self.state_dim, self.points = config.state_dim, config.network.points

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        state, pts = split_obs(obs, self.state_dim, self.points)
        return torch.cat([self.encoder(pts), state], dim=-1)


class ActorCriticBranches(nn.Module):
    def __init__(self, point_dim: int, config: ResidualConfig):
        super().__init__()
        self.point_dim = point_dim
        self.actor = Branch(point_dim, config.state_dim, config.network, use_points=config.network.actor_points)
        self.critic = Branch(point_dim, config.state_dim, config.network)
        self.latent_dim_pi = self.latent_dim_vf = self.actor.out_dim

    def _split(self, f):
        return f[:, :self.point_dim], f[:, self.point_dim:]

    def forward(self, features: torch.Tensor):
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return self.actor(*self._split(features))

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.critic(*self._split(features))


class ResidualActorCriticPolicy(ActorCriticPolicy):
    def __init__(self, observation_space, action_space, lr_schedule, residual_config: ResidualConfig | None = None,
                 **kwargs):
        self.residual_config = residual_config or ResidualConfig()
        kwargs.setdefault("log_std_init", self.residual_config.network.log_std_init)
        kwargs.setdefault("features_extractor_class", PointFeatures)
        kwargs.setdefault("features_extractor_kwargs", {"config": self.residual_config})
        kwargs.setdefault("share_features_extractor", True)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = ActorCriticBranches(self.features_extractor.encoder.out_dim, self.residual_config)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        cfg = self.residual_config
        if cfg.init_at_primitive and cfg.uses_primitive:
            with torch.no_grad():
                self.action_net.weight.zero_()
                bias = torch.zeros(cfg.out_dim)
                if cfg.mode in ("full", "no_residual"):
                    bias[:N_ACT] = 1.0  # a^s = 1
                self.action_net.bias.copy_(bias)

    def actor_output(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic network output (B, out_dim), with gradients (e.g. for behaviour cloning)."""
        return actor_mean(lambda o: self.extract_features(o, self.pi_features_extractor), self.mlp_extractor.actor,
                          self.action_net, self.mlp_extractor.point_dim, self.residual_config.state_dim, obs)

    @torch.inference_mode()
    def mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic network output (B, out_dim), without SB3's numpy round trip."""
        return self.actor_output(obs)


def actor_mean(features, actor: nn.Module, action_net: nn.Module, point_dim: int, state_dim: int,
               obs: torch.Tensor) -> torch.Tensor:
    """The actor's deterministic output for ``obs``: ``features`` (the PointNet feature, then the state), the
    actor branch, ``action_net``. An actor without points skips the PointNet pass (only the critic needs it)."""
    if not actor.uses_points:
        return action_net(actor.forward_state(obs[:, :state_dim]))
    f = features(obs)
    return action_net(actor(f[:, :point_dim], f[:, point_dim:]))


ACTOR_FORMAT = "graspgf_residual_actor_v1"


def is_actor_key(k: str) -> bool:
    return not (k.startswith("mlp_extractor.critic") or k.startswith("value_net") or k.startswith("vf_features"))


def export_actor(policy: ResidualActorCriticPolicy, config: ResidualConfig, path, **meta) -> None:
    """Write the actor (encoder, actor branch, action_net, log_std) in fp16, atomically."""
    import os
    from pathlib import Path
    path = Path(path)
    sd = {k: v.detach().cpu().half() for k, v in policy.state_dict().items() if is_actor_key(k)}
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format": ACTOR_FORMAT, "config": config.to_dict(), "actor": sd, **meta}, tmp)
    os.replace(tmp, path)


def copy_actor(src: ResidualActorCriticPolicy, dst: ResidualActorCriticPolicy) -> None:
    """Copy the actor's weights (encoder, actor branch, action_net, log_std) of ``src`` into ``dst``;
    ``dst``'s critic stays as it is."""
    dst.load_state_dict({k: v for k, v in src.state_dict().items() if is_actor_key(k)}, strict=False)


def load_actor(path, device: str = "cpu") -> tuple[ResidualActorCriticPolicy, ResidualConfig, dict]:
    """A policy with the exported actor's weights (critic left at its init) and its config."""
    d = torch.load(path, map_location=device, weights_only=False)
    if d.get("format") != ACTOR_FORMAT:
        raise ValueError(f"{path}: not a residual actor export (format {d.get('format')!r})")
    cfg = ResidualConfig.from_dict(d["config"])
    policy = make_policy(cfg)
    missing = policy.load_state_dict({k: v.float() for k, v in d["actor"].items()}, strict=False).missing_keys
    bad = [k for k in missing if is_actor_key(k)]
    if bad:
        raise ValueError(f"{path}: actor weights missing {bad[:5]}")
    return policy.eval(), cfg, {k: v for k, v in d.items() if k not in ("actor", "config")}


def make_policy(cfg: ResidualConfig) -> ResidualActorCriticPolicy:
    """A standalone policy for ``cfg`` (the spaces as :class:`~graspgf_drake.residual.vec_env.ResidualVecEnv` has them)."""
    from graspgf_drake.residual.vec_env import ACTION_BOUND
    bound = ACTION_BOUND if cfg.uses_primitive else 1.0
    return ResidualActorCriticPolicy(gym.spaces.Box(-1.0, 1.0, (cfg.obs_dim,)),
                                     gym.spaces.Box(-bound, bound, (cfg.out_dim,)), lambda _: 3e-4,
                                     residual_config=cfg)


class ActorMean(nn.Module):
    """obs (B, obs_dim) -> the deterministic output (B, out_dim): features, actor branch, action_net."""

    def __init__(self, policy: ResidualActorCriticPolicy):
        super().__init__()
        self.features = policy.pi_features_extractor
        self.actor = policy.mlp_extractor.actor
        self.point_dim = policy.mlp_extractor.point_dim
        self.state_dim = policy.residual_config.state_dim
        self.action_net = policy.action_net

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return actor_mean(self.features, self.actor, self.action_net, self.point_dim, self.state_dim, obs)


def traced_actor(policy: ResidualActorCriticPolicy, obs_dim: int):
    """A frozen TorchScript trace of :class:`ActorMean` at batch 1 (~1.5x faster than eager on one
    core), checked against the eager module; the eager module if tracing fails."""
    import warnings
    mod = ActorMean(policy).eval()
    x = torch.rand(1, obs_dim) * 2 - 1
    try:
        with torch.inference_mode(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tr = torch.jit.freeze(torch.jit.trace(mod, (x,), check_trace=False))
            if not torch.allclose(tr(x), mod(x), atol=1e-5, rtol=1e-4):
                raise RuntimeError("traced actor disagrees with the eager one")
        return tr
    except Exception as e:  # noqa: BLE001
        warnings.warn(f"residual actor: TorchScript trace failed ({e}); running eagerly")
        return mod
