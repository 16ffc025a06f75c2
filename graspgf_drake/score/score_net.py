"""The GraspGF score network s(J~ | o, b, t) and the primitive action derived from it.

Inputs (paper, Implementation Details): normalised joints J~ (B, 18), the object cloud o and the
wrist pose b. The cloud is projected into the wrist frame inside the network (batched), encoded by
PointNet++ into 512-D; the joints are encoded into 1024-D by an MLP; t by Gaussian Fourier features
into 512-D. Named variants (:data:`ARCHS`): ``small`` (the default config, raw joints, one trunk
MLP to 18-D), ``released`` (the authors' code: sin/cos joints, 36-D state and score, the condition
concatenated again before the second trunk MLP), ``wide`` (small's encoder under released's trunk
widths) and ``fine`` (small with twice the encoder's SA centres). The output is divided by std(t)
(score_sde's ``scale_by_sigma``): the network then predicts -z, an O(1) quantity at every noise level,
instead of a score whose size grows like 1/std(t) as t -> 0.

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
from graspgf_drake.score.pointnet2 import Groups, PointNet2Config, PointNet2Encoder, SAConfig, build_groups, gather
from graspgf_drake.score.sde import VPSDE
from graspgf_drake.torch_rotations import quat_to_matrix

N_JOINTS = len(hd.ACTUATED_JOINTS)


JOINT_ENCODINGS = ("raw", "sincos", "sincos36")
ACTIVATIONS = {"silu": nn.SiLU, "relu": nn.ReLU}


@dataclass(frozen=True)
class ScoreNetConfig:
    """Sizes of the score network. The defaults are the ``small`` variant (what every checkpoint
    before the ``released`` variant was trained with); :meth:`released` is the authors' network.

    ``joint_encoding``:
      * ``"raw"``: the state is the 18 normalised joints J; the net sees J and outputs an 18-D score.
      * ``"sincos"``: the state is J, the net sees [J, sin(pi J), cos(pi J)] (54-D), 18-D score.
      * ``"sincos36"``: the released code's ``space='riemann'``: the state is x = [sin J_0, cos J_0,
        sin J_1, cos J_1, ...] (36-D, interleaved, J in radians-as-normalised-units); diffusion,
        DSM and sampling happen in that 36-D space, and the 36-D score s is mapped back to J by the
        chain rule d/dJ_j (x . s) = cos J_j s_sin,j - sin J_j s_cos,j (:meth:`ScoreNet.joint_score`).
    ``fusion2``: empty: one MLP [cond, joints, time] -> fusion... -> out. Non-empty (released): MLP1
    [object, joints, time] -> fusion (no activation after its last layer), then the condition
    [object, time] is concatenated again and MLP2 -> fusion2... -> out.
    """

    pointnet: PointNet2Config = field(default_factory=PointNet2Config)
    joint_hidden: int = 256
    joint_dim: int = 1024
    time_dim: int = 512
    fourier_scale: float = 16.0
    fusion: tuple[int, ...] = (256, 256)
    joint_encoding: str = "raw"
    beta_min: float = 0.1
    beta_max: float = 10.0
    activation: str = "silu"        # joint MLP, time projection and trunk (the encoder always uses ReLU)
    fusion2: tuple[int, ...] = ()

    def __post_init__(self):
        if self.joint_encoding not in JOINT_ENCODINGS:
            raise ValueError(f"joint_encoding must be one of {JOINT_ENCODINGS}, got {self.joint_encoding!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {tuple(ACTIVATIONS)}, got {self.activation!r}")

    @property
    def state_dim(self) -> int:
        """Dimension of the diffused state x (and of the network's output score)."""
        return 2 * N_JOINTS if self.joint_encoding == "sincos36" else N_JOINTS

    @classmethod
    def small(cls) -> "ScoreNetConfig":
        """Today's small network (~1 ms a^p at batch 1 on one CPU core): 512 points, SA 64 x 16 and
        16 x 16, raw joints, SiLU, one trunk MLP. Equal to ``ScoreNetConfig()``."""
        return cls()

    @classmethod
    def released(cls) -> "ScoreNetConfig":
        """The network of the authors' released code (human-assisting-dex-grasp,
        Networks/SDENets_update.py ``CondScoreModel`` with hidden_dim 1024, embed_dim 512,
        space='riemann', relative=True; Networks/pointnet2/pointnet2_backbone.py):
        1024 points; SA1 512 centres r 0.04 32 nbrs MLP 64,64,128; SA2 256 centres r 0.1 16 nbrs MLP
        128,128,256; SA3 global 256,512,1024; object head 1024,512; joints sin/cos 36 -> 1024 -> 1024;
        time Gaussian Fourier (scale 30) 512 -> 512; trunk 2048 -> 1024 -> 1024, condition again,
        2048 -> 1024 -> 36; ReLU. Deviations (shared with ``small``): no BatchNorm in the encoder,
        local offsets divided by the SA radius and global coordinates by 0.1 m."""
        pn = PointNet2Config(n_points=1024, sa=(SAConfig(512, 0.04, 32, (64, 64, 128)),
                                                SAConfig(256, 0.1, 16, (128, 128, 256))),
                             global_mlp=(256, 512, 1024), head=(1024, 512))
        return cls(pointnet=pn, joint_hidden=1024, joint_dim=1024, time_dim=512, fourier_scale=30.0,
                   fusion=(1024, 1024), fusion2=(1024,), joint_encoding="sincos36", activation="relu")

    @classmethod
    def wide(cls) -> "ScoreNetConfig":
        """The small network's encoder (512 points, SA 64 x 16 / 16 x 16) under the released network's
        trunk widths: joints 1024 -> 1024, trunk 1024 -> 1024, the condition concatenated again,
        1024 -> out; raw joints, SiLU; 6.8 M parameters. The trunk costs little beside the encoder on a
        CPU (a bare training step ~1.2x the small's; ~460 samples/s in a real run on 2 threads), so it
        asks whether the primitive is limited by its trunk's capacity at a price the CPU can pay."""
        return cls(joint_hidden=1024, fusion=(1024, 1024), fusion2=(1024,))

    @classmethod
    def fine(cls) -> "ScoreNetConfig":
        """The small network with twice the encoder's resolution: SA 128 x 16 (r 0.04) and 32 x 16
        (r 0.08) centres instead of 64 and 16, the same widths and weights (training ~4x slower than
        the small's: ~170 against ~700 samples/s on 2 threads): asks whether the coarse second layer
        (16 centres) limits a^p's grasp."""
        pn = PointNet2Config(sa=(SAConfig(128, 0.04, 16, (32, 64)), SAConfig(32, 0.08, 16, (64, 128))))
        return cls(pointnet=pn)

    def to_dict(self) -> dict:
        return {"pointnet": self.pointnet.to_dict(), "joint_hidden": self.joint_hidden, "joint_dim": self.joint_dim,
                "time_dim": self.time_dim, "fourier_scale": self.fourier_scale, "fusion": list(self.fusion),
                "joint_encoding": self.joint_encoding, "beta_min": self.beta_min, "beta_max": self.beta_max,
                "activation": self.activation, "fusion2": list(self.fusion2)}

    @classmethod
    def from_dict(cls, d: dict) -> "ScoreNetConfig":
        """Inverse of :meth:`to_dict`. Keys added after the first checkpoints (``activation``,
        ``fusion2``, ``pointnet.head``) default to the small network's values, so old files load
        unchanged."""
        d = dict(d)
        d["pointnet"] = PointNet2Config.from_dict(d["pointnet"])
        d["fusion"] = tuple(int(w) for w in d["fusion"])
        d["fusion2"] = tuple(int(w) for w in d.get("fusion2", ()))
        return cls(**d)


ARCHS = {"small": ScoreNetConfig.small, "wide": ScoreNetConfig.wide, "fine": ScoreNetConfig.fine,
         "released": ScoreNetConfig.released}


def arch_config(name: str) -> ScoreNetConfig:
    """The named architecture (``small`` or ``released``)."""
    if name not in ARCHS:
        raise ValueError(f"unknown architecture {name!r}; choose one of {sorted(ARCHS)}")
    return ARCHS[name]()


def mlp(widths: list[int], act: type[nn.Module], last_act: bool) -> nn.Sequential:
    """Linear layers through ``widths`` with ``act`` between them (and after the last if ``last_act``)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(widths[:-1], widths[1:])):
        layers.append(nn.Linear(a, b))
        if last_act or i < len(widths) - 2:
            layers.append(act())
    return nn.Sequential(*layers)


def sincos_embed(joints_n: torch.Tensor) -> torch.Tensor:
    """(B, 18) -> (B, 36) interleaved [sin J_0, cos J_0, sin J_1, ...] (the released ``action2grad``)."""
    return torch.stack([torch.sin(joints_n), torch.cos(joints_n)], dim=-1).reshape(joints_n.shape[0], -1)


def sincos_chain_rule(score_x: torch.Tensor, joints_n: torch.Tensor) -> torch.Tensor:
    """Score (B, 36) on x = sincos_embed(J) -> (B, 18) on J: d/dJ (x(J) . s) = cos J s_sin - sin J s_cos
    (the released ``action2grad(..., inv=True, cur_x=...)``)."""
    s = score_x.reshape(score_x.shape[0], -1, 2)
    return torch.cos(joints_n) * s[..., 0] - torch.sin(joints_n) * s[..., 1]


def sincos_to_joints(x: torch.Tensor) -> torch.Tensor:
    """(B, 36) -> (B, 18): atan2(sin, cos) per joint (the released inverse ``action2grad``)."""
    s = x.reshape(x.shape[0], -1, 2)
    return torch.atan2(s[..., 0], s[..., 1])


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
    """t -> [sin(2 pi W t), cos(2 pi W t)] with fixed W ~ N(0, scale^2), then a Linear + activation."""

    def __init__(self, dim: int, scale: float, act: type[nn.Module] = nn.SiLU):
        super().__init__()
        self.register_buffer("W", torch.randn(dim // 2) * scale)
        self.proj = nn.Sequential(nn.Linear(dim, dim), act())

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        a = 2 * math.pi * t[:, None] * self.W[None, :]
        return self.proj(torch.cat([torch.sin(a), torch.cos(a)], dim=-1))


@dataclass
class PreparedCloud:
    """A cloud on the model's device with its rigid-invariant PointNet++ grouping (see pointnet2)."""

    cloud: torch.Tensor   # (B, N, 3)
    groups: Groups


class ScoreNet(nn.Module):
    """s(x | o, b, t) on the diffused state x (the normalised joints, or their sin/cos for
    ``joint_encoding="sincos36"``; see :class:`ScoreNetConfig`). Split in two so callers can cache
    the condition: ``encode(cloud, wrist_pos, wrist_quat) -> (B, cond_dim)`` and
    ``forward(x, t, cond) -> (B, state_dim)``; :meth:`joint_score` gives the score on the joints."""

    def __init__(self, cfg: ScoreNetConfig = ScoreNetConfig()):
        super().__init__()
        self.cfg = cfg
        self.sde = VPSDE(cfg.beta_min, cfg.beta_max)
        self.encoder = PointNet2Encoder(cfg.pointnet)
        act = ACTIVATIONS[cfg.activation]
        j_in = {"raw": N_JOINTS, "sincos": 3 * N_JOINTS, "sincos36": 2 * N_JOINTS}[cfg.joint_encoding]
        self.joint_mlp = mlp([j_in, cfg.joint_hidden, cfg.joint_dim], act, last_act=True)
        self.time_embed = GaussianFourierTime(cfg.time_dim, cfg.fourier_scale, act)
        d_in = cfg.pointnet.out_dim + cfg.joint_dim + cfg.time_dim
        out = cfg.state_dim
        if cfg.fusion2:
            self.fusion = mlp([d_in, *cfg.fusion], act, last_act=False)
            self.fusion2 = mlp([cfg.fusion[-1] + cfg.pointnet.out_dim + cfg.time_dim, *cfg.fusion2, out], act,
                               last_act=False)
        else:
            self.fusion = mlp([d_in, *cfg.fusion, out], act, last_act=False)
            self.fusion2 = None
        self.register_buffer("joint_lower", torch.as_tensor(hd.ACTUATED_LOWER, dtype=torch.float32), persistent=False)
        self.register_buffer("joint_upper", torch.as_tensor(hd.ACTUATED_UPPER, dtype=torch.float32), persistent=False)
        self._prepared: OrderedDict[bytes, PreparedCloud] = OrderedDict()

    @property
    def state_dim(self) -> int:
        return self.cfg.state_dim

    # -- joints <-> diffused state -----------------------------------------------------------------
    def embed(self, joints_n: torch.Tensor) -> torch.Tensor:
        """Normalised joints (B, 18) -> the diffused state x (B, state_dim)."""
        return sincos_embed(joints_n) if self.cfg.joint_encoding == "sincos36" else joints_n

    def to_joints(self, x: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`embed` (atan2 of each sin/cos pair for ``sincos36``)."""
        return sincos_to_joints(x) if self.cfg.joint_encoding == "sincos36" else x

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
    def score_state(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """:meth:`forward` without the input checks (what traced code calls)."""
        j = x
        if self.cfg.joint_encoding == "sincos":
            j = torch.cat([j, torch.sin(math.pi * j), torch.cos(math.pi * j)], dim=-1)
        tf = self.time_embed(t)
        h = self.fusion(torch.cat([cond, self.joint_mlp(j), tf], dim=-1))
        if self.fusion2 is not None:
            h = self.fusion2(torch.cat([h, cond, tf], dim=-1))
        return h / self.sde.std(t)[:, None]

    def forward(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """Score (B, state_dim) of the state x (B, state_dim) at noise level t (B,) given the encoded
        condition (B, cond_dim). For ``raw``/``sincos`` the state is the normalised joints."""
        check_input("x" if self.cfg.joint_encoding == "sincos36" else "joints_n", x, (None, self.state_dim),
                    self.device)
        b = x.shape[0]
        check_input("t", t, (b,), self.device)
        check_input("cond", cond, (b, self.cond_dim), self.device)
        return self.score_state(x, t, cond)

    def joint_score_unchecked(self, joints_n: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """:meth:`joint_score` without the input checks (traceable)."""
        if self.cfg.joint_encoding == "sincos36":
            return sincos_chain_rule(self.score_state(sincos_embed(joints_n), t, cond), joints_n)
        return self.score_state(joints_n, t, cond)

    def joint_score(self, joints_n: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """Score (B, 18) on the normalised joints: the state score, mapped back by the chain rule for
        ``sincos36`` (for ``raw``/``sincos`` it is :meth:`forward`)."""
        check_input("joints_n", joints_n, (None, N_JOINTS), self.device)
        b = joints_n.shape[0]
        check_input("t", t, (b,), self.device)
        check_input("cond", cond, (b, self.cond_dim), self.device)
        return self.joint_score_unchecked(joints_n, t, cond)

    def score(self, joints_n, t, cloud, wrist_pos, wrist_quat, groups: Groups | None = None) -> torch.Tensor:
        """Convenience: ``joint_score(joints_n, t, encode(cloud, wrist_pos, wrist_quat, groups))`` (B, 18)."""
        return self.joint_score(joints_n, t, self.encode(cloud, wrist_pos, wrist_quat, groups))
