"""Grasp energy of DexGraspNet (Wang et al. 2023) for a batch of posed hands and one object.

E = w_fc E_fc + w_dis E_dis + w_pen E_pen + w_spen E_spen + w_joints E_joints + w_table E_table,
each a (B,) tensor, differentiable in the hand pose. The object enters through :class:`ObjectField`
(a signed-distance grid, negative inside, trilinearly interpolated with ``grid_sample``, plus a
surface point cloud); the hand through :class:`~graspgf_drake.grasps.hand_kinematics.HandState`,
whose capsules and palm box give the hand's signed distance analytically.

Why a grid: exact mesh distance (``trimesh.proximity.signed_distance``) took 9 s for a 128-face
cylinder and ~8 min for a 20k-face mesh at 64^3 here; the grid is built once per object in about a
second (see :func:`signed_distance_grid`) and then costs one ``grid_sample`` per query.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch
import trimesh
from scipy.spatial import cKDTree

from graspgf_drake.grasps.hand_kinematics import HandKinematics, HandState

ENERGY_TERMS = ("fc", "dis", "pen", "spen", "joints", "table")


@dataclass(frozen=True)
class EnergyWeights:
    """Weights of the energy terms (DexGraspNet's defaults, plus the table)."""

    fc: float = 1.0
    dis: float = 100.0
    pen: float = 100.0
    spen: float = 10.0
    joints: float = 1.0
    table: float = 100.0

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


# ----------------------------------------------------------------------------------------------
# Object signed-distance field
# ----------------------------------------------------------------------------------------------
def signed_distance_grid(mesh: trimesh.Trimesh, lo: np.ndarray, hi: np.ndarray, resolution: int,
                         n_surface_samples: int = 100_000, n_coarse_samples: int = 5_000, k_sign: int = 4, band_voxels: float = 5.0,
                         seed: int = 0) -> np.ndarray:
    """Signed distance (negative inside) of a watertight mesh on a regular grid, indexed [ix, iy, iz].

    Two levels, because KD-tree queries of all 64^3 points against dense samples took ~11 s here:
    (1) everywhere, |d| from ``n_coarse_samples`` surface samples (error ~1 mm) with the sign of
    trimesh's voxel fill at the grid pitch; (2) within ``band_voxels`` voxels of the surface, |d|
    from ``n_surface_samples`` samples (~0.3 mm) with the sign voted by the ``k_sign`` nearest
    samples' face normals (the voxel fill is only right to a voxel). ~1 s for a 6 cm object at 64^3.
    """
    if not mesh.is_watertight:
        raise ValueError("signed_distance_grid needs a watertight mesh (inside/outside is undefined otherwise)")
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    spacing = (hi - lo) / (resolution - 1)
    axes = [np.linspace(lo[i], hi[i], resolution) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = mesh.voxelized(spacing.min()).fill().is_filled(grid)
    pts, face = trimesh.sample.sample_surface(mesh, n_surface_samples, seed=seed)
    nrm = mesh.face_normals[face]
    coarse, _ = cKDTree(pts[:n_coarse_samples]).query(grid)
    sdf = np.where(inside, -coarse, coarse)
    near = coarse < band_voxels * spacing.max()
    dist, idx = cKDTree(pts).query(grid[near], k=k_sign)
    side = np.einsum("nkj,nkj->nk", grid[near][:, None, :] - pts[idx], nrm[idx])
    sdf[near] = np.where((side < 0).sum(axis=1) > k_sign // 2, -dist[:, 0], dist[:, 0])
    return sdf.reshape((resolution,) * 3)


class ObjectField:
    """An object as the energy sees it: SDF grid (+ its normalised gradient) and a surface cloud.

    Queries outside the grid return sdf(clamped point) + distance to the grid box: continuous, with
    a gradient that still points at the object, so far-away hands are pulled in.
    """

    def __init__(self, sdf: np.ndarray, lo: np.ndarray, hi: np.ndarray, cloud: np.ndarray,
                 dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu"):
        sdf = np.asarray(sdf, dtype=float)
        if sdf.ndim != 3:
            raise ValueError(f"sdf grid must be 3-D [ix, iy, iz]; got shape {sdf.shape}")
        t = dict(dtype=dtype, device=device)
        self.lo, self.hi = torch.tensor(lo, **t), torch.tensor(hi, **t)
        spacing = (np.asarray(hi) - np.asarray(lo)) / (np.array(sdf.shape) - 1)
        grad = np.stack(np.gradient(sdf, *spacing), axis=0)                      # (3, nx, ny, nz)
        grad /= np.linalg.norm(grad, axis=0, keepdims=True) + 1e-12
        # grid_sample wants (N, C, D, H, W) with the sample's (x, y, z) indexing (W, H, D).
        self._sdf = torch.tensor(sdf.transpose(2, 1, 0)[None, None].copy(), **t)
        self._normal = torch.tensor(grad.transpose(0, 3, 2, 1)[None].copy(), **t)
        self.cloud = torch.tensor(np.asarray(cloud), **t)

    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh, resolution: int = 64, margin: float = 0.03,
                  n_cloud: int = 1024, seed: int = 0, dtype: torch.dtype = torch.float32,
                  device: str | torch.device = "cpu") -> ObjectField:
        """Grid over the mesh bounds grown by ``margin`` (m); ``n_cloud`` surface points for E_pen."""
        if not isinstance(mesh, trimesh.Trimesh):
            raise TypeError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
        if resolution < 8:
            raise ValueError(f"resolution must be >= 8, got {resolution}")
        lo, hi = mesh.bounds[0] - margin, mesh.bounds[1] + margin
        sdf = signed_distance_grid(mesh, lo, hi, resolution, seed=seed)
        cloud, _ = trimesh.sample.sample_surface(mesh, n_cloud, seed=seed + 1)
        return cls(sdf, lo, hi, cloud, dtype=dtype, device=device)

    def _sample(self, volume: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        shape = points.shape[:-1]
        u = 2.0 * (points.reshape(1, -1, 1, 1, 3) - self.lo) / (self.hi - self.lo) - 1.0
        out = torch.nn.functional.grid_sample(volume, u, mode="bilinear", padding_mode="border",
                                              align_corners=True)              # (1, C, N, 1, 1)
        return out[0, :, :, 0, 0].T.reshape(shape + (volume.shape[1],))

    def sdf(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) points in the object frame -> (...) signed distance, negative inside."""
        clamped = torch.maximum(torch.minimum(points, self.hi), self.lo)
        outside = (points - clamped).norm(dim=-1)
        return self._sample(self._sdf, clamped)[..., 0] + outside

    def normals(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) -> (..., 3) outward unit normals (the normalised SDF gradient)."""
        clamped = torch.maximum(torch.minimum(points, self.hi), self.lo)
        return torch.nn.functional.normalize(self._sample(self._normal, clamped), dim=-1)


# ----------------------------------------------------------------------------------------------
# Geometry helpers
# ----------------------------------------------------------------------------------------------
def point_segment_distance(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """|p - closest point on segment ab|, broadcasting over leading dims."""
    ab = b - a
    t = (((p - a) * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-12)).clamp(0.0, 1.0)
    return (p - (a + t[..., None] * ab)).norm(dim=-1)


def segment_segment_distance(a0, a1, b0, b1) -> torch.Tensor:
    """Distance between segments [a0,a1] and [b0,b1] (Ericson, Real-Time Collision Detection 5.1.9)."""
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a = (d1 * d1).sum(-1).clamp_min(1e-12)
    e = (d2 * d2).sum(-1).clamp_min(1e-12)
    f = (d2 * r).sum(-1)
    c = (d1 * r).sum(-1)
    b = (d1 * d2).sum(-1)
    denom = (a * e - b * b).clamp_min(1e-12)
    s = ((b * f - c * e) / denom).clamp(0.0, 1.0)
    t = (b * s + f) / e
    # t outside [0, 1]: clamp it and recompute s for the clamped t.
    t_c = t.clamp(0.0, 1.0)
    s = torch.where(t != t_c, ((t_c * b - c) / a).clamp(0.0, 1.0), s)
    return ((a0 + s[..., None] * d1) - (b0 + t_c[..., None] * d2)).norm(dim=-1)


def box_sdf(points_local: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    """Signed distance to an origin-centred box with half extents ``half`` (points in its frame)."""
    q = points_local.abs() - half
    return q.clamp_min(0.0).norm(dim=-1) + q.max(dim=-1).values.clamp_max(0.0)


def to_box_frame(points: torch.Tensor, box_transform: torch.Tensor) -> torch.Tensor:
    """(B, N, 3) world points -> the palm box frame, with box_transform (B, 4, 4)."""
    rot, trans = box_transform[:, :3, :3], box_transform[:, :3, 3]
    return (points - trans[:, None]) @ rot


def capsule_distances(hand: HandKinematics, state: HandState, points: torch.Tensor,
                      capsules: torch.Tensor | None = None) -> torch.Tensor:
    """Signed distance (B, N, K) of points (B, N, 3) to each capsule (or the ``capsules`` subset).

    Computed in each capsule's link frame, where every capsule core runs along z (as
    hand_description defines them): one batched matmul instead of a generic segment projection.
    """
    k = torch.arange(len(hand.capsule_link_names), device=points.device) if capsules is None else capsules
    links = state.link_transforms[:, hand.capsule_link_ids[k]]                  # (B, K, 4, 4)
    local = (points[:, None] - links[:, :, None, :3, 3]) @ links[..., :3, :3]  # (B, K, N, 3)
    a, b = hand.capsule_a_local[k], hand.capsule_b_local[k]                    # (K, 3), same x, y
    z = local[..., 2]
    dz = z - torch.minimum(torch.maximum(z, a[:, None, 2]), b[:, None, 2])
    dxy = local[..., :2] - a[:, None, :2]
    d = (dxy.square().sum(-1) + dz.square()).clamp_min(1e-18).sqrt() - hand.capsule_radius[k][:, None]
    return d.transpose(1, 2)


def _points_batch(state: HandState, points: torch.Tensor) -> torch.Tensor:
    if points.dim() == 2:
        return points[None].expand(state.link_transforms.shape[0], -1, -1)
    if points.dim() != 3 or points.shape[0] != state.link_transforms.shape[0]:
        raise ValueError(f"points must be (N, 3) or (B, N, 3) with B = {state.link_transforms.shape[0]}; "
                         f"got {tuple(points.shape)}")
    return points


def hand_sdf(hand: HandKinematics, state: HandState, points: torch.Tensor) -> torch.Tensor:
    """Signed distance (B, N) of points (B, N, 3) or (N, 3) to the hand (capsules and palm box)."""
    points = _points_batch(state, points)
    d_caps = capsule_distances(hand, state, points).min(dim=-1).values
    d_box = box_sdf(to_box_frame(points, state.box_transform), hand.box_half_extents)
    return torch.minimum(d_caps, d_box)


def hand_penetration(hand: HandKinematics, state: HandState, points: torch.Tensor) -> torch.Tensor:
    """sum over points of max(0, -hand_sdf), (B,): equal to the dense form in value and gradient.

    Only points inside a capsule carry a gradient, so the dense (B, N, K) distances are taken
    without autograd (that dense pass with a graph was 3/4 of an optimiser step) and only the
    penetrating (point, nearest capsule) pairs are recomputed with it.
    """
    points = _points_batch(state, points)
    with torch.no_grad():
        d_all = capsule_distances(hand, state, points)
        d_min, k_min = d_all.min(dim=-1)
    bi, ni = (d_min < 0).nonzero(as_tuple=True)
    d_caps = d_min
    if len(bi):
        sub = _sub_state(state, bi)
        d_in = capsule_distances(hand, sub, points[bi, ni][:, None], capsules=None)[:, 0]   # (M, K)
        d_in = d_in.gather(1, k_min[bi, ni][:, None])[:, 0]
        d_caps = d_min.index_put((bi, ni), d_in)
    d_box = box_sdf(to_box_frame(points, state.box_transform), hand.box_half_extents)
    return (-torch.minimum(d_caps, d_box)).clamp_min(0.0).sum(dim=-1)


def _sub_state(state: HandState, rows: torch.Tensor) -> HandState:
    """The hand state of batch rows ``rows`` (repeats allowed); only the link transforms are kept."""
    lt = state.link_transforms[rows]
    return HandState(lt, *(None,) * 6)


# ----------------------------------------------------------------------------------------------
# Energy terms, each (B,)
# ----------------------------------------------------------------------------------------------
def force_closure_energy(points: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
    """DexGraspNet's E_fc = ||G^T c||^2: net wrench of unit normal forces at the contacts.

    points, normals (B, n, 3) in the object frame (origin = centre of mass). G stacks [I; [x]_x]
    per contact, so G^T c = [sum c_i; sum x_i x c_i]; zero when unit pushes can balance.
    """
    force = normals.sum(dim=1)
    torque = torch.cross(points, normals, dim=-1).sum(dim=1)
    return (force * force).sum(-1) + (torque * torque).sum(-1)


def distance_energy(obj: ObjectField, points: torch.Tensor) -> torch.Tensor:
    """E_dis: sum of |signed distance| of the selected contact points to the object surface."""
    return obj.sdf(points).abs().sum(dim=-1)


def penetration_energy(hand: HandKinematics, state: HandState, obj: ObjectField) -> torch.Tensor:
    """E_pen: object cloud points inside the hand + hand surface points inside the object (m, summed)."""
    into_hand = hand_penetration(hand, state, obj.cloud)
    into_object = (-obj.sdf(state.surface_points)).clamp_min(0.0).sum(dim=-1)
    return into_hand + into_object


def self_penetration_energy(hand: HandKinematics, state: HandState, n_box_samples: int = 5) -> torch.Tensor:
    """E_spen: overlap depth of link pairs that may collide (capsule-capsule exact, capsule-palm sampled)."""
    i, j = hand.capsule_pairs[:, 0], hand.capsule_pairs[:, 1]
    d = segment_segment_distance(state.capsule_a[:, i], state.capsule_b[:, i],
                                 state.capsule_a[:, j], state.capsule_b[:, j])
    caps = (hand.capsule_radius[i] + hand.capsule_radius[j] - d).clamp_min(0.0).sum(dim=-1)
    k = hand.box_capsules
    t = torch.linspace(0.0, 1.0, n_box_samples, dtype=d.dtype, device=d.device)[None, None, :, None]
    a, b = state.capsule_a[:, k, None], state.capsule_b[:, k, None]
    samples = (a + t * (b - a)).flatten(1, 2)                                   # (B, Q * S, 3)
    d_box = box_sdf(to_box_frame(samples, state.box_transform), hand.box_half_extents)
    d_box = d_box.reshape(d.shape[0], len(k), n_box_samples).min(dim=-1).values
    palm = (hand.capsule_radius[k] - d_box).clamp_min(0.0).sum(dim=-1)
    return caps + palm


def joint_limit_energy(hand: HandKinematics, joints: torch.Tensor) -> torch.Tensor:
    """E_joints: how far (rad, summed) the actuated joints are outside their limits."""
    return ((joints - hand.upper).clamp_min(0.0) + (hand.lower - joints).clamp_min(0.0)).sum(dim=-1)


def table_energy(hand: HandKinematics, state: HandState, table_z: float) -> torch.Tensor:
    """E_table: depth below the table plane z = table_z of every capsule and palm-box corner."""
    low = torch.minimum(state.capsule_a[..., 2], state.capsule_b[..., 2]) - hand.capsule_radius
    caps = (table_z - low).clamp_min(0.0).sum(dim=-1)
    signs = torch.tensor([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                         dtype=low.dtype, device=low.device)
    corners = (signs * hand.box_half_extents) @ state.box_transform[:, :3, :3].transpose(1, 2)
    corners_z = corners[..., 2] + state.box_transform[:, None, 2, 3]
    return caps + (table_z - corners_z).clamp_min(0.0).sum(dim=-1)


def grasp_energy(hand: HandKinematics, state: HandState, joints: torch.Tensor, contact_idx: torch.Tensor,
                 obj: ObjectField, table_z: float, weights: EnergyWeights = EnergyWeights()
                 ) -> dict[str, torch.Tensor]:
    """All terms (B,) keyed by ENERGY_TERMS, plus 'total' (weighted sum).

    contact_idx (B, n_contact) selects contact candidates of ``state`` (indices into
    ``hand.n_contact_candidates``).
    """
    if contact_idx.dim() != 2 or contact_idx.shape[0] != joints.shape[0]:
        raise ValueError(f"contact_idx must be (B, n_contact) with B = {joints.shape[0]}; got {tuple(contact_idx.shape)}")
    gather = contact_idx[..., None].expand(-1, -1, 3)
    points = state.contact_points.gather(1, gather)
    normals = obj.normals(points).detach()     # as DexGraspNet: normals follow the surface, not the gradient
    terms = {
        "fc": force_closure_energy(points, normals),
        "dis": distance_energy(obj, points),
        "pen": penetration_energy(hand, state, obj),
        "spen": self_penetration_energy(hand, state),
        "joints": joint_limit_energy(hand, joints),
        "table": table_energy(hand, state, table_z),
    }
    w = weights.as_dict()
    terms["total"] = sum(w[k] * terms[k] for k in ENERGY_TERMS)
    return terms
