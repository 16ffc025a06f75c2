"""The residual policy's network (the released code's shape, sizes from :class:`NetworkConfig`).

Input: one flat vector per env, ``[state (state_dim), points (P * 3)]`` (:mod:`.observation`).
A PointNet encoder (conv1d 3 -> channels..., ReLU, max-pool over the points) is shared by actor and
critic; each of them has its own branches: point feature -> ``point_hidden`` (ELU), state ->
``state_hidden`` (ELU), concat -> ``head_hidden`` (ELU). The last linear layers (action 36 / 18,
value 1) and the state-independent log-std are Stable-Baselines3's (:mod:`.sb3_policy`).

The released encoder is pretrained as a score network's object encoder; ours (PointNet++ in
:mod:`graspgf_drake.score`) has a different shape, so this PointNet is trained from scratch.
"""

from __future__ import annotations

import torch
from torch import nn

from graspgf_drake.residual.config import NetworkConfig


class PointNetEncoder(nn.Module):
    """(B, P, 3) -> (B, channels[-1]) : shared 1x1 convs with ReLU, then max over the points."""

    def __init__(self, channels: tuple[int, ...]):
        super().__init__()
        layers, c_in = [], 3
        for i, c in enumerate(channels):
            layers.append(nn.Conv1d(c_in, c, 1))
            if i < len(channels) - 1:
                layers.append(nn.ReLU())
            c_in = c
        self.net = nn.Sequential(*layers)
        self.out_dim = c_in

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        return self.net(points.transpose(1, 2)).amax(dim=-1)


def mlp(sizes: list[int]) -> nn.Sequential:
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ELU()]
    return nn.Sequential(*layers)


class Branch(nn.Module):
    """One of actor / critic: point feature and state, each through its MLP, concatenated, head MLP.
    ``use_points`` False: no point MLP, the head reads the state MLP alone (the point feature is ignored)."""

    def __init__(self, point_dim: int, state_dim: int, cfg: NetworkConfig, use_points: bool = True):
        super().__init__()
        self.point = mlp([point_dim, cfg.point_hidden]) if use_points else None
        self.state = mlp([state_dim, *cfg.state_hidden])
        self.head = mlp([(cfg.point_hidden if use_points else 0) + cfg.state_hidden[-1], *cfg.head_hidden])
        self.out_dim = cfg.head_hidden[-1]

    @property
    def uses_points(self) -> bool:
        return self.point is not None

    def forward(self, point_feature: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        if self.point is None:
            return self.forward_state(state)
        return self.head(torch.cat([self.point(point_feature), self.state(state)], dim=-1))

    def forward_state(self, state: torch.Tensor) -> torch.Tensor:
        """A branch without points: the state alone (no point feature needs computing)."""
        if self.point is not None:
            raise RuntimeError("this branch reads the point feature")
        return self.head(self.state(state))


def split_obs(obs: torch.Tensor, state_dim: int, points: int) -> tuple[torch.Tensor, torch.Tensor]:
    return obs[:, :state_dim], obs[:, state_dim:state_dim + 3 * points].reshape(obs.shape[0], points, 3)


class ActorCriticTrunk(nn.Module):
    """Encoder + actor and critic branches; ``forward(obs) -> (latent_pi, latent_vf)``."""

    def __init__(self, state_dim: int, cfg: NetworkConfig):
        super().__init__()
        self.cfg, self.state_dim = cfg, state_dim
        self.encoder = PointNetEncoder(cfg.channels)
        self.actor = Branch(self.encoder.out_dim, state_dim, cfg, use_points=cfg.actor_points)
        self.critic = Branch(self.encoder.out_dim, state_dim, cfg)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        state, pts = split_obs(obs, self.state_dim, self.cfg.points)
        f = self.encoder(pts)
        return self.actor(f, state), self.critic(f, state)
