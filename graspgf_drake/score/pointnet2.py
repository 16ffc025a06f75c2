"""PointNet++ (single-scale grouping) in plain torch: no compiled extension, CPU and CUDA alike.

Qi et al., "PointNet++" (2017): set-abstraction (SA) layers each pick centres by farthest point
sampling (FPS), gather up to k neighbours within a radius of every centre (ball query), run a shared
MLP on the neighbours' (local coordinates, features) and max-pool per centre; a last "global" SA
pools everything into one feature vector.

Why the grouping is separate from the network: FPS and ball query depend only on distances between
points, which a rigid transform preserves. So the indices computed for a cloud in the object frame
are exactly the ones the wrist-frame cloud would give, for every wrist pose. :func:`build_groups`
computes them once per object (``Groups``); the encoder then only gathers, transforms and runs MLPs.
That makes the policy loop (new wrist pose every tick, same object) and training (a few objects,
many grasps) cheap. FPS starts from point 0, so it is deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


def farthest_point_sample(points: torch.Tensor, n_samples: int) -> torch.Tensor:
    """Indices (B, S) of S farthest-point-sampled points of ``points`` (B, N, 3), starting at point 0.

    Vectorised over the batch and the points; the only Python loop is over the S centres.
    """
    b, n, _ = points.shape
    if n_samples > n:
        raise ValueError(f"farthest_point_sample: asked for {n_samples} samples from {n} points")
    idx = torch.zeros(b, n_samples, dtype=torch.long, device=points.device)
    dist = torch.full((b, n), float("inf"), dtype=points.dtype, device=points.device)
    farthest = torch.zeros(b, dtype=torch.long, device=points.device)
    rows = torch.arange(b, device=points.device)
    for i in range(n_samples):
        idx[:, i] = farthest
        centre = points[rows, farthest][:, None, :]
        dist = torch.minimum(dist, ((points - centre) ** 2).sum(-1))
        farthest = dist.argmax(-1)
    return idx


def ball_query(points: torch.Tensor, centres: torch.Tensor, radius: float, k: int) -> torch.Tensor:
    """Indices (B, S, k) of the first k points (in index order) within ``radius`` of each centre.

    As in the reference CUDA kernel, a centre with fewer than k neighbours repeats its first one;
    every centre is itself a cloud point, so it always has at least one.
    """
    b, n, _ = points.shape
    d2 = torch.cdist(centres, points) ** 2
    idx = torch.arange(n, device=points.device).expand(b, centres.shape[1], n).clone()
    idx[d2 > radius**2] = n
    idx = idx.sort(dim=-1).values[..., :k]
    if idx.shape[-1] < k:  # fewer points than k in the whole cloud
        idx = torch.cat([idx, idx.new_full((*idx.shape[:2], k - idx.shape[-1]), n)], dim=-1)
    first = idx[..., :1].expand_as(idx)
    return torch.where(idx == n, first, idx)


def gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Batched gather: x (B, N, C), idx (B, ...) -> (B, ..., C)."""
    b = x.shape[0]
    flat = idx.reshape(b, -1)
    out = torch.gather(x, 1, flat[..., None].expand(-1, -1, x.shape[-1]))
    return out.reshape(*idx.shape, x.shape[-1])


@dataclass(frozen=True)
class SAConfig:
    n_centres: int
    radius: float
    n_neighbours: int
    mlp: tuple[int, ...]


@dataclass(frozen=True)
class PointNet2Config:
    """Widths and grouping of the encoder; the defaults are tuned for ~1 ms batch-1 CPU latency."""

    n_points: int = 512          # the input cloud is FPS-subsampled to this many points first
    # Measured on one CPU core (bench/bench_score.py): SA(128, r, 32 nbrs) layers cost ~2 ms per call
    # alone; 64 x 16 and 16 x 16 groups keep the whole primitive action near 1 ms.
    sa: tuple[SAConfig, ...] = (SAConfig(64, 0.04, 16, (32, 64)), SAConfig(16, 0.08, 16, (64, 128)))
    global_mlp: tuple[int, ...] = (256, 512)
    global_scale: float = 0.1    # metres; absolute centre coordinates are divided by it in the global SA
    # Per-cloud MLP after the global max-pool (ReLU after every layer); () = none. The released
    # GraspGF code has 1024 -> 1024 -> 512 here (its ``obj_global_enc``).
    head: tuple[int, ...] = ()

    @property
    def out_dim(self) -> int:
        return self.head[-1] if self.head else self.global_mlp[-1]

    def to_dict(self) -> dict:
        return {"n_points": self.n_points, "sa": [[s.n_centres, s.radius, s.n_neighbours, list(s.mlp)] for s in self.sa],
                "global_mlp": list(self.global_mlp), "global_scale": self.global_scale, "head": list(self.head)}

    @classmethod
    def from_dict(cls, d: dict) -> "PointNet2Config":
        """Inverse of :meth:`to_dict`; keys added later (``head``) default to the old behaviour."""
        return cls(n_points=int(d["n_points"]),
                   sa=tuple(SAConfig(int(c), float(r), int(k), tuple(int(w) for w in m)) for c, r, k, m in d["sa"]),
                   global_mlp=tuple(int(w) for w in d["global_mlp"]), global_scale=float(d["global_scale"]),
                   head=tuple(int(w) for w in d.get("head", ())))


@dataclass
class Groups:
    """Rigid-invariant grouping of a batch of clouds: subsample indices, then per SA layer the centre
    indices (into the previous level's points) and the neighbour indices (B, S, k)."""

    subsample: torch.Tensor
    centres: list[torch.Tensor]
    neighbours: list[torch.Tensor]

    def index(self, rows: torch.Tensor) -> "Groups":
        """The groups of the clouds ``rows`` (e.g. object_index of a training batch)."""
        return Groups(self.subsample[rows], [c[rows] for c in self.centres], [n[rows] for n in self.neighbours])

    def to(self, device) -> "Groups":
        return Groups(self.subsample.to(device), [c.to(device) for c in self.centres],
                      [n.to(device) for n in self.neighbours])

    def __len__(self) -> int:
        return self.subsample.shape[0]


@torch.no_grad()
def build_groups(cloud: torch.Tensor, cfg: PointNet2Config) -> Groups:
    """FPS + ball query for every SA layer of ``cloud`` (B, N, 3), in any frame (rigid invariance)."""
    if cloud.ndim != 3 or cloud.shape[-1] != 3:
        raise ValueError(f"build_groups: cloud must have shape (B, N, 3), got {tuple(cloud.shape)}")
    if cloud.shape[1] == cfg.n_points:  # the whole cloud (the released 1024 points): no subsampling
        sub = torch.arange(cfg.n_points, device=cloud.device).expand(cloud.shape[0], -1).contiguous()
    else:
        sub = farthest_point_sample(cloud, cfg.n_points)
    pts = gather(cloud, sub)
    centres, neighbours = [], []
    for sa in cfg.sa:
        c = farthest_point_sample(pts, sa.n_centres)
        cpts = gather(pts, c)
        neighbours.append(ball_query(pts, cpts, sa.radius, sa.n_neighbours))
        centres.append(c)
        pts = cpts
    return Groups(sub, centres, neighbours)


def shared_mlp(widths: list[int]) -> nn.Sequential:
    """Per-point MLP on the last (channel) axis, ReLU after every layer (no BatchNorm: keeps
    training deterministic and batch-1 inference identical to training-time behaviour)."""
    layers: list[nn.Module] = []
    for a, b in zip(widths[:-1], widths[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers)


class PointNet2Encoder(nn.Module):
    """(B, N, 3) cloud -> (B, out_dim) global feature. Local coordinates are divided by the SA radius
    so every layer sees O(1) inputs whatever the object size."""

    def __init__(self, cfg: PointNet2Config = PointNet2Config()):
        super().__init__()
        self.cfg = cfg
        mlps, c_in = [], 0
        for sa in cfg.sa:
            mlps.append(shared_mlp([3 + c_in, *sa.mlp]))
            c_in = sa.mlp[-1]
        self.sa_mlps = nn.ModuleList(mlps)
        self.global_mlp = shared_mlp([3 + c_in, *cfg.global_mlp])
        self.head = shared_mlp([cfg.global_mlp[-1], *cfg.head]) if cfg.head else None

    def forward(self, cloud: torch.Tensor, groups: Groups | None = None) -> torch.Tensor:
        if cloud.ndim != 3 or cloud.shape[-1] != 3:
            raise ValueError(f"PointNet2Encoder: cloud must have shape (B, N, 3), got {tuple(cloud.shape)}")
        if groups is None:
            groups = build_groups(cloud, self.cfg)
        if len(groups) != cloud.shape[0]:
            raise ValueError(f"PointNet2Encoder: {len(groups)} groups for a batch of {cloud.shape[0]} clouds")
        return self.forward_subsampled(gather(cloud, groups.subsample), groups)

    def forward_subsampled(self, pts: torch.Tensor, groups: Groups) -> torch.Tensor:
        """As :meth:`forward` for points already gathered by ``groups.subsample`` (B, n_points, 3);
        lets callers transform only the points the encoder uses."""
        feats = None
        for sa, mlp, c_idx, n_idx in zip(self.cfg.sa, self.sa_mlps, groups.centres, groups.neighbours):
            centres = gather(pts, c_idx)                                   # (B, S, 3)
            local = (gather(pts, n_idx) - centres[:, :, None, :]) / sa.radius  # (B, S, k, 3)
            x = local if feats is None else torch.cat([local, gather(feats, n_idx)], dim=-1)
            feats = mlp(x).amax(dim=2)                                     # (B, S, C)
            pts = centres
        x = torch.cat([pts / self.cfg.global_scale, feats], dim=-1)
        g = self.global_mlp(x).amax(dim=1)
        return g if self.head is None else self.head(g)
