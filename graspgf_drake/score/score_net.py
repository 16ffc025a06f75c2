"""The GraspGF score network s(J~ | o, b, t) and the primitive action derived from it.

Inputs (paper, Implementation Details): normalised joints J~ (B, 18), the object cloud o and the
wrist pose b. The cloud is projected into the wrist frame inside the network (batched), encoded by
PointNet++ into 512-D; the joints are encoded into 1024-D by an MLP; t by Gaussian Fourier features
into 512-D. The concatenation goes through an MLP to 18-D, and the output is divided by std(t)
(score_sde's ``scale_by_sigma``): the network then predicts -z, an O(1) quantity at every noise
level, instead of a score whose size grows like 1/std(t) as t -> 0.

The primitive action a^p built on this network lives in :mod:`graspgf_drake.score.primitive`.

Frames: the cloud and the wrist pose must be in the same frame F (the object frame O as stored in the
grasp data set, or the world W in the policy loop); ``wrist_pos``/``wrist_quat`` (wxyz) is the pose of
``rh_wrist`` in F, and the cloud in the wrist frame is R^T (p - wrist_pos).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from graspgf_drake import hand_description as hd
from graspgf_drake.score.pointnet2 import Groups, PointNet2Config, PointNet2Encoder, build_groups, gather
from graspgf_drake.score.sde import VPSDE
from graspgf_drake.torch_rotations import quat_to_matrix

N_JOINTS = len(hd.ACTUATED_JOINTS)


@dataclass(frozen=True)
class ScoreNetConfig:
    pointnet: PointNet2Config = field(default_factory=PointNet2Config)
    joint_hidden: int = 256
    joint_dim: int = 1024
    time_dim: int = 512
    fourier_scale: float = 16.0
    fusion: tuple[int, ...] = (256, 256)
    joint_encoding: str = "raw"   # "raw": J; "sincos": [J, sin(pi J), cos(pi J)]
    beta_min: float = 0.1
    beta_max: float = 10.0

    def __post_init__(self):
        if self.joint_encoding not in ("raw", "sincos"):
            raise ValueError(f"joint_encoding must be 'raw' or 'sincos', got {self.joint_encoding!r}")

    def to_dict(self) -> dict:
        return {"pointnet": self.pointnet.to_dict(), "joint_hidden": self.joint_hidden, "joint_dim": self.joint_dim,
                "time_dim": self.time_dim, "fourier_scale": self.fourier_scale, "fusion": list(self.fusion),
                "joint_encoding": self.joint_encoding, "beta_min": self.beta_min, "beta_max": self.beta_max}

    @classmethod
    def from_dict(cls, d: dict) -> "ScoreNetConfig":
        d = dict(d)
        d["pointnet"] = PointNet2Config.from_dict(d["pointnet"])
        d["fusion"] = tuple(int(w) for w in d["fusion"])
        return cls(**d)


def project_to_wrist(cloud: torch.Tensor, wrist_pos: torch.Tensor, wrist_quat: torch.Tensor) -> torch.Tensor:
    """Cloud (B, N, 3) in F -> wrist frame: p_wrist = R^T (p - t), as row vectors (p - t) @ R."""
    return torch.bmm(cloud - wrist_pos[:, None, :], quat_to_matrix(wrist_quat))


def check_input(name: str, x: torch.Tensor, shape: tuple, device: torch.device) -> None:
    """Raise ValueError naming ``name`` for a wrong shape (None = any size), device or non-finite values."""
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor, got {type(x).__name__}")
    if x.ndim != len(shape) or any(s is not None and a != s for a, s in zip(x.shape, shape)):
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {tuple(x.shape)}")
    if x.device != device:
        raise ValueError(f"{name}: tensor is on {x.device}, the model is on {device}")
    if not torch.isfinite(x).all():
        raise ValueError(f"{name}: contains NaN or infinite values")


class GaussianFourierTime(nn.Module):
    """t -> [sin(2 pi W t), cos(2 pi W t)] with fixed W ~ N(0, scale^2), then a Linear + SiLU."""

    def __init__(self, dim: int, scale: float):
        super().__init__()
        self.register_buffer("W", torch.randn(dim // 2) * scale)
        self.proj = nn.Sequential(nn.Linear(dim, dim), nn.SiLU())

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        a = 2 * math.pi * t[:, None] * self.W[None, :]
        return self.proj(torch.cat([torch.sin(a), torch.cos(a)], dim=-1))


@dataclass
class PreparedCloud:
    """A cloud on the model's device with its rigid-invariant PointNet++ grouping (see pointnet2)."""

    cloud: torch.Tensor   # (B, N, 3)
    groups: Groups


class ScoreNet(nn.Module):
    """s(J~ | o, b, t) on normalised joints. Split in two so callers can cache the condition:
    ``encode(cloud, wrist_pos, wrist_quat) -> (B, 512)`` and ``forward(joints_n, t, cond) -> (B, 18)``."""

    def __init__(self, cfg: ScoreNetConfig = ScoreNetConfig()):
        super().__init__()
        self.cfg = cfg
        self.sde = VPSDE(cfg.beta_min, cfg.beta_max)
        self.encoder = PointNet2Encoder(cfg.pointnet)
        j_in = N_JOINTS * (3 if cfg.joint_encoding == "sincos" else 1)
        self.joint_mlp = nn.Sequential(nn.Linear(j_in, cfg.joint_hidden), nn.SiLU(),
                                       nn.Linear(cfg.joint_hidden, cfg.joint_dim), nn.SiLU())
        self.time_embed = GaussianFourierTime(cfg.time_dim, cfg.fourier_scale)
        widths = [cfg.pointnet.out_dim + cfg.joint_dim + cfg.time_dim, *cfg.fusion]
        layers: list[nn.Module] = []
        for a, b in zip(widths[:-1], widths[1:]):
            layers += [nn.Linear(a, b), nn.SiLU()]
        layers.append(nn.Linear(widths[-1], N_JOINTS))
        self.fusion = nn.Sequential(*layers)
        self.register_buffer("joint_lower", torch.as_tensor(hd.ACTUATED_LOWER, dtype=torch.float32), persistent=False)
        self.register_buffer("joint_upper", torch.as_tensor(hd.ACTUATED_UPPER, dtype=torch.float32), persistent=False)
        self._prepared: OrderedDict[bytes, PreparedCloud] = OrderedDict()

    @property
    def device(self) -> torch.device:
        return self.joint_mlp[0].weight.device

    @property
    def cond_dim(self) -> int:
        return self.cfg.pointnet.out_dim

    # -- condition -------------------------------------------------------------------------------
    def prepare_cloud(self, cloud: torch.Tensor | np.ndarray) -> PreparedCloud:
        """Move ``cloud`` ((N, 3) or (B, N, 3)) to the model and compute its grouping once."""
        c = torch.as_tensor(np.asarray(cloud, np.float32) if isinstance(cloud, np.ndarray) else cloud,
                            dtype=torch.float32).to(self.device)
        if c.ndim == 2:
            c = c[None]
        check_input("cloud", c, (None, None, 3), self.device)
        if c.shape[1] < self.cfg.pointnet.n_points:
            raise ValueError(f"cloud: has {c.shape[1]} points, the encoder needs at least {self.cfg.pointnet.n_points}")
        return PreparedCloud(c, build_groups(c, self.cfg.pointnet))

    def prepared(self, cloud: torch.Tensor | np.ndarray | PreparedCloud) -> PreparedCloud:
        """``prepare_cloud`` with a small cache keyed by the cloud's exact bytes (policy loops pass the
        same object cloud every tick; the grouping is then computed once)."""
        if isinstance(cloud, PreparedCloud):
            return cloud
        arr = cloud.detach().cpu().numpy() if isinstance(cloud, torch.Tensor) else np.asarray(cloud)
        key = arr.astype(np.float32, copy=False).tobytes() + str(arr.shape).encode()
        hit = self._prepared.get(key)
        if hit is not None and hit.cloud.device == self.device:
            self._prepared.move_to_end(key)
            return hit
        prep = self.prepare_cloud(arr)
        self._prepared[key] = prep
        if len(self._prepared) > 16:
            self._prepared.popitem(last=False)
        return prep

    def encode(self, cloud: torch.Tensor | PreparedCloud, wrist_pos: torch.Tensor, wrist_quat: torch.Tensor,
               groups: Groups | None = None) -> torch.Tensor:
        """Global feature (B, 512) of the cloud seen from the wrist. A single cloud (1, N, 3) is shared
        by all B wrist poses; ``groups`` (from :func:`build_groups`) skips FPS / ball query."""
        if isinstance(cloud, PreparedCloud):
            cloud, groups = cloud.cloud, cloud.groups
        check_input("wrist_pos", wrist_pos, (None, 3), self.device)
        b = wrist_pos.shape[0]
        check_input("wrist_quat", wrist_quat, (b, 4), self.device)
        check_input("cloud", cloud, (None, None, 3), self.device)
        if cloud.shape[0] == 1 and b > 1:
            cloud = cloud.expand(b, -1, -1)
            if groups is not None and len(groups) == 1:
                groups = groups.index(torch.zeros(b, dtype=torch.long, device=cloud.device))
        if cloud.shape[0] != b:
            raise ValueError(f"cloud: batch {cloud.shape[0]} does not match {b} wrist poses")
        if groups is None:
            groups = build_groups(cloud, self.cfg.pointnet)
        if len(groups) != b:
            raise ValueError(f"groups: {len(groups)} clouds for a batch of {b} wrist poses")
        # Gather the subsampled points first so only those are transformed (rigid invariance).
        pts = gather(cloud, groups.subsample)
        return self.encoder.forward_subsampled(project_to_wrist(pts, wrist_pos, wrist_quat), groups)

    # -- score -----------------------------------------------------------------------------------
    def forward(self, joints_n: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """Score (B, 18) of normalised joints at noise level t (B,) given the encoded condition (B, 512)."""
        check_input("joints_n", joints_n, (None, N_JOINTS), self.device)
        b = joints_n.shape[0]
        check_input("t", t, (b,), self.device)
        check_input("cond", cond, (b, self.cond_dim), self.device)
        j = joints_n
        if self.cfg.joint_encoding == "sincos":
            j = torch.cat([j, torch.sin(math.pi * j), torch.cos(math.pi * j)], dim=-1)
        h = torch.cat([cond, self.joint_mlp(j), self.time_embed(t)], dim=-1)
        return self.fusion(h) / self.sde.std(t)[:, None]

    def score(self, joints_n, t, cloud, wrist_pos, wrist_quat, groups: Groups | None = None) -> torch.Tensor:
        """Convenience: ``forward(joints_n, t, encode(cloud, wrist_pos, wrist_quat, groups))``."""
        return self(joints_n, t, self.encode(cloud, wrist_pos, wrist_quat, groups))
