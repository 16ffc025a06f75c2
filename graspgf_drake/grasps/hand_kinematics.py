"""Batched, differentiable forward kinematics of the ShadowHand in torch, with the hand geometry the
grasp energy needs (surface samples, contact candidates, capsules, palm box) carried along.

Why torch and not Drake: grasp synthesis evaluates hundreds of candidate hands per step and needs
gradients of the energy with respect to the wrist pose and joints. The kinematics come from
pytorch-kinematics, fed a kinematics-only URDF written from :mod:`graspgf_drake.hand_description`
(pytorch-kinematics 0.10 cannot parse our SDF: it rejects ``<capsule>`` geometry), so the chain and
the Drake model share one source of truth. The coupling J1 = J2 is applied here: callers pass only
the 18 actuated joints (``ACTUATED_JOINTS`` order).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytorch_kinematics as pk
import torch
import trimesh

from graspgf_drake import hand_description as hd
from graspgf_drake.torch_rotations import quat_to_matrix

#: Rotation inputs accepted by :meth:`HandKinematics.forward`: (B,6) two columns of R, (B,4) wxyz, (B,3,3).
ROTATION_SHAPES = ((6,), (4,), (3, 3))


# ----------------------------------------------------------------------------------------------
# Rotations
# ----------------------------------------------------------------------------------------------
def rot6d_to_matrix(r6: torch.Tensor) -> torch.Tensor:
    """(..., 6) = the first two columns of R, flattened [c0, c1] -> (..., 3, 3) by Gram-Schmidt.

    The 6D representation (Zhou et al. 2019) is continuous, unlike quaternions/Euler angles, so
    gradient steps on it never jump.
    """
    a1, a2 = r6[..., 0:3], r6[..., 3:6]
    b1 = torch.nn.functional.normalize(a1, dim=-1)
    b2 = torch.nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def matrix_to_rot6d(rot: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 6), the inverse of :func:`rot6d_to_matrix` on rotation matrices."""
    return torch.cat([rot[..., :, 0], rot[..., :, 1]], dim=-1)


def matrix_to_quat(rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions [w, x, y, z] with w >= 0 (numpy)."""
    from scipy.spatial.transform import Rotation

    rot = np.asarray(rot, dtype=float)
    xyzw = Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat()
    wxyz = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    wxyz *= np.where(wxyz[:, :1] < 0, -1.0, 1.0)
    return wxyz.reshape(rot.shape[:-2] + (4,))


def rotation_from_input(rot: torch.Tensor) -> torch.Tensor:
    """Any of ROTATION_SHAPES (batched) -> (B, 3, 3)."""
    if rot.shape[-1:] == (6,) and rot.dim() == 2:
        return rot6d_to_matrix(rot)
    if rot.shape[-1:] == (4,) and rot.dim() == 2:
        return quat_to_matrix(rot)
    if rot.shape[-2:] == (3, 3) and rot.dim() == 3:
        return rot
    raise ValueError(f"wrist rotation must be (B,6) rot6d, (B,4) wxyz quaternion or (B,3,3); got {tuple(rot.shape)}")


# ----------------------------------------------------------------------------------------------
# Model description derived from hand_description
# ----------------------------------------------------------------------------------------------
def hand_urdf() -> str:
    """A kinematics-only URDF of the hand (no geometry, no inertia), for pytorch-kinematics."""
    def v(t):
        return " ".join(repr(float(x)) for x in t)

    lines = ['<robot name="shadow_hand">']
    lines += [f'  <link name="{link.name}"/>' for link in hd.LINKS]
    for j in hd.JOINTS:
        kind = "fixed" if j.name == hd.PREFIX + "palm_mount" else "revolute"
        lines.append(
            f'  <joint name="{j.name}" type="{kind}"><parent link="{j.parent}"/><child link="{j.child}"/>'
            f'<origin xyz="{v(j.xyz)}" rpy="{v(j.rpy)}"/><axis xyz="{v(j.axis)}"/>'
            f'<limit lower="{j.lower}" upper="{j.upper}" effort="{j.effort}" velocity="{j.velocity}"/></joint>')
    lines.append("</robot>")
    return "\n".join(lines)


def _capsule_segment(cap: hd.Capsule) -> tuple[np.ndarray, np.ndarray]:
    """End points of the capsule's core segment in its link frame (as the SDF writer places it)."""
    cx, cy, cz = cap.center
    half = 0.5 * cap.cylinder_length
    return np.array([cx, cy, cz - half]), np.array([cx, cy, cz + half])


def _parent_joint(link_name: str) -> hd.Joint:
    for j in hd.JOINTS:
        if j.child == link_name:
            return j
    raise KeyError(f"no joint has child link {link_name!r}")


def _pad_direction(link_name: str) -> np.ndarray:
    """The link's palm-side direction: where its tip moves when its joint flexes (axis x +z)."""
    axis = np.asarray(_parent_joint(link_name).axis, dtype=float)
    d = np.cross(axis / np.linalg.norm(axis), [0.0, 0.0, 1.0])
    return d / np.linalg.norm(d)


def _rotate_about_z(v: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


DISTAL_LINKS = hd.FINGERTIP_BODIES
MIDDLE_LINKS = tuple(hd.PREFIX + s for s in ("ffmiddle", "mfmiddle", "rfmiddle", "lfmiddle", "thmiddle"))
PALM_LINK = hd.PREFIX + "palm"


@dataclass(frozen=True)
class ContactLayout:
    """How many contact candidates go on each link type (the set is fixed for a model instance)."""

    distal_along: tuple[float, ...] = (0.2, 0.5, 0.8)     # fractions of the core segment
    middle_along: tuple[float, ...] = (0.3, 0.7)
    around_deg: tuple[float, ...] = (-35.0, 0.0, 35.0)    # angles about the link axis from the pad direction
    distal_tip: bool = True                               # one more on the tip sphere, 45 deg up from the pad
    palm_grid: tuple[int, int] = (3, 3)                   # (x, z) grid on the palm's -y face
    palm_fill: float = 0.7                                # fraction of the face the grid spans


def _contact_candidates(layout: ContactLayout) -> tuple[list[str], np.ndarray, np.ndarray]:
    names, pts, nrms = [], [], []
    for link_name in DISTAL_LINKS + MIDDLE_LINKS:
        (cap,) = [g for g in hd.LINK_BY_NAME[link_name].geometry if isinstance(g, hd.Capsule)]
        a, b = _capsule_segment(cap)
        pad = _pad_direction(link_name)
        along = layout.distal_along if link_name in DISTAL_LINKS else layout.middle_along
        for f in along:
            for ang in layout.around_deg:
                n = _rotate_about_z(pad, np.deg2rad(ang))
                names.append(link_name)
                pts.append(a + f * (b - a) + cap.radius * n)
                nrms.append(n)
        if link_name in DISTAL_LINKS and layout.distal_tip:
            n = (pad + np.array([0.0, 0.0, 1.0])) / np.sqrt(2.0)
            names.append(link_name)
            pts.append(b + cap.radius * n)
            nrms.append(n)
    (box,) = [g for g in hd.LINK_BY_NAME[PALM_LINK].geometry if isinstance(g, hd.Box)]
    nx, nz = layout.palm_grid
    for u in np.linspace(-0.5, 0.5, nx) * layout.palm_fill * box.size[0]:
        for w in np.linspace(-0.5, 0.5, nz) * layout.palm_fill * box.size[2]:
            names.append(PALM_LINK)
            pts.append(np.array([box.center[0] + u, box.center[1] - 0.5 * box.size[1], box.center[2] + w]))
            nrms.append(np.array([0.0, -1.0, 0.0]))
    return names, np.array(pts), np.array(nrms)


def _surface_samples(density_per_cm2: float, min_per_link: int, max_per_link: int,
                     seed: int) -> tuple[list[str], np.ndarray]:
    """Area-uniform points on every link's capsules/boxes (fixed seed: the set is part of the model)."""
    names, pts = [], []
    for k, link in enumerate(hd.LINKS):
        for g in link.geometry:
            if isinstance(g, hd.Capsule):
                m = trimesh.creation.capsule(height=g.cylinder_length, radius=g.radius, count=[16, 16])
                m.apply_translation(np.asarray(g.center))
            elif isinstance(g, hd.Box):
                m = trimesh.creation.box(extents=g.size)
                m.apply_translation(np.asarray(g.center))
            else:
                raise TypeError(f"unknown geometry {type(g).__name__} on link {link.name}")
            n = int(np.clip(round(m.area * 1e4 * density_per_cm2), min_per_link, max_per_link))
            p, _ = trimesh.sample.sample_surface(m, n, seed=seed + k)
            names += [link.name] * n
            pts.append(np.asarray(p))
    return names, np.concatenate(pts, axis=0)


def _collides(link_a: str, link_b: str) -> bool:
    """Self-collision between two links is checked unless a filter group holds both (as in Drake)."""
    if link_a == link_b:
        return False
    return not any(link_a in grp and link_b in grp for grp in hd.COLLISION_FILTER_GROUPS.values())


# ----------------------------------------------------------------------------------------------
# Forward kinematics
# ----------------------------------------------------------------------------------------------
@dataclass
class HandState:
    """The posed hand for a batch of B candidates, everything in the caller's (object/world) frame."""

    link_transforms: torch.Tensor   # (B, L, 4, 4), L = len(HandKinematics.link_names)
    surface_points: torch.Tensor    # (B, Ns, 3)
    contact_points: torch.Tensor    # (B, Nc, 3) all contact candidates
    contact_normals: torch.Tensor   # (B, Nc, 3) outward unit normals of the hand at the candidates
    capsule_a: torch.Tensor         # (B, K, 3) capsule core segment start
    capsule_b: torch.Tensor         # (B, K, 3) capsule core segment end
    box_transform: torch.Tensor     # (B, 4, 4) palm box centre frame (axes = palm axes)

    def link_positions(self) -> torch.Tensor:
        """(B, L, 3) origins of the link frames."""
        return self.link_transforms[..., :3, 3]


class HandKinematics:
    """The ShadowHand's torch FK and geometry. One instance per dtype/device; cheap to call.

    Attributes fixed at construction (all tensors on ``device``):
      link_names (L,), surface_link_ids (Ns,), contact_link_ids (Nc,), capsule_link_names (K,),
      capsule_radius (K,), capsule_a_local / capsule_b_local (K, 3) core segments in link frames, box_half_extents (3,), capsule_pairs (P, 2) capsule-capsule pairs that
      may self-collide, box_capsules (Q,) capsules that may collide with the palm box.
    """

    def __init__(self, dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu",
                 contact_layout: ContactLayout = ContactLayout(), surface_density_per_cm2: float = 1.0,
                 surface_min_per_link: int = 16, surface_max_per_link: int = 64, surface_seed: int = 0):
        self.dtype, self.device = dtype, torch.device(device)
        self.chain = pk.build_chain_from_urdf(hand_urdf()).to(dtype=dtype, device=self.device)
        chain_joints = list(self.chain.get_joint_parameter_names())
        if sorted(chain_joints) != sorted(hd.FINGER_JOINTS):
            raise RuntimeError(f"pytorch-kinematics chain joints {chain_joints} differ from hand_description")
        act = {n: i for i, n in enumerate(hd.ACTUATED_JOINTS)}
        coupled = dict(hd.COUPLED_PAIRS)
        # For each chain joint, which actuated joint drives it (J1 takes its J2's value).
        self._chain_from_actuated = torch.tensor(
            [act[coupled.get(n, n)] for n in chain_joints], dtype=torch.long, device=self.device)

        self.link_names = tuple(link.name for link in hd.LINKS)
        self.link_index = {n: i for i, n in enumerate(self.link_names)}
        self._frame_indices = self.chain.get_frame_indices(*self.link_names)

        t = dict(dtype=dtype, device=self.device)
        names, pts, nrms = _contact_candidates(contact_layout)
        self.contact_link_ids = torch.tensor([self.link_index[n] for n in names], device=self.device)
        self._contact_local = torch.tensor(pts, **t)
        self._contact_normal_local = torch.tensor(nrms, **t)
        #: Which finger (0..4 = FF, MF, RF, LF, TH) or 5 = palm each candidate belongs to.
        self.contact_finger = torch.tensor([_finger_of(n) for n in names], device=self.device)

        names, pts = _surface_samples(surface_density_per_cm2, surface_min_per_link, surface_max_per_link,
                                      surface_seed)
        self.surface_link_ids = torch.tensor([self.link_index[n] for n in names], device=self.device)
        self._surface_local = torch.tensor(pts, **t)

        caps, a, b, r = [], [], [], []
        for link in hd.LINKS:
            for g in link.geometry:
                if isinstance(g, hd.Capsule):
                    sa, sb = _capsule_segment(g)
                    caps.append(link.name), a.append(sa), b.append(sb), r.append(g.radius)
        self.capsule_link_names = tuple(caps)
        self.capsule_link_ids = torch.tensor([self.link_index[n] for n in caps], device=self.device)
        self.capsule_a_local = torch.tensor(np.array(a), **t)
        self.capsule_b_local = torch.tensor(np.array(b), **t)
        self.capsule_radius = torch.tensor(r, **t)
        (box,) = [g for g in hd.LINK_BY_NAME[PALM_LINK].geometry if isinstance(g, hd.Box)]
        self.box_half_extents = torch.tensor(box.size, **t) * 0.5
        box_local = torch.eye(4, **t)
        box_local[:3, 3] = torch.tensor(box.center, **t)
        self._box_local = box_local
        self._palm_id = self.link_index[PALM_LINK]
        self.capsule_pairs = torch.tensor(
            [(i, j) for i in range(len(caps)) for j in range(i + 1, len(caps)) if _collides(caps[i], caps[j])],
            dtype=torch.long, device=self.device).reshape(-1, 2)
        self.box_capsules = torch.tensor([i for i, n in enumerate(caps) if _collides(PALM_LINK, n)],
                                         dtype=torch.long, device=self.device)

        self.lower = torch.tensor(hd.ACTUATED_LOWER, **t)
        self.upper = torch.tensor(hd.ACTUATED_UPPER, **t)

    @property
    def n_contact_candidates(self) -> int:
        return int(self._contact_local.shape[0])

    def full_joints(self, joints: torch.Tensor) -> torch.Tensor:
        """(B, 18) actuated joints -> (B, 22) in the chain's joint order, with J1 = J2."""
        if joints.dim() != 2 or joints.shape[1] != len(hd.ACTUATED_JOINTS):
            raise ValueError(f"joints must be (B, {len(hd.ACTUATED_JOINTS)}) in ACTUATED_JOINTS order; "
                             f"got {tuple(joints.shape)}")
        return joints[:, self._chain_from_actuated]

    def link_transforms_local(self, joints: torch.Tensor) -> torch.Tensor:
        """(B, L, 4, 4) link poses in the rh_wrist frame."""
        tfs = self.chain.forward_kinematics(self.full_joints(joints), frame_indices=self._frame_indices)
        return torch.stack([tfs[n].get_matrix() for n in self.link_names], dim=1)

    def forward(self, wrist_pos: torch.Tensor, wrist_rot: torch.Tensor, joints: torch.Tensor) -> HandState:
        """Pose the hand: wrist_pos (B,3), wrist_rot (B,6)|(B,4)|(B,3,3), joints (B,18) radians."""
        if wrist_pos.dim() != 2 or wrist_pos.shape[1] != 3:
            raise ValueError(f"wrist_pos must be (B, 3); got {tuple(wrist_pos.shape)}")
        rot = rotation_from_input(wrist_rot)
        if not (rot.shape[0] == wrist_pos.shape[0] == joints.shape[0]):
            raise ValueError(f"batch sizes differ: wrist_pos {wrist_pos.shape[0]}, wrist_rot {rot.shape[0]}, "
                             f"joints {joints.shape[0]}")
        bsz = wrist_pos.shape[0]
        wrist = torch.zeros(bsz, 4, 4, dtype=rot.dtype, device=rot.device)
        wrist[:, :3, :3] = rot
        wrist[:, :3, 3] = wrist_pos
        wrist[:, 3, 3] = 1.0
        links = wrist[:, None] @ self.link_transforms_local(joints)           # (B, L, 4, 4)
        rl, tl = links[..., :3, :3], links[..., :3, 3]

        def place(ids, local):
            return (rl[:, ids] @ local[None, :, :, None]).squeeze(-1) + tl[:, ids]

        def turn(ids, local):
            return (rl[:, ids] @ local[None, :, :, None]).squeeze(-1)

        return HandState(
            link_transforms=links,
            surface_points=place(self.surface_link_ids, self._surface_local),
            contact_points=place(self.contact_link_ids, self._contact_local),
            contact_normals=turn(self.contact_link_ids, self._contact_normal_local),
            capsule_a=place(self.capsule_link_ids, self.capsule_a_local),
            capsule_b=place(self.capsule_link_ids, self.capsule_b_local),
            box_transform=links[:, self._palm_id] @ self._box_local,
        )

    __call__ = forward


def _finger_of(link_name: str) -> int:
    short = link_name[len(hd.PREFIX):]
    for k, f in enumerate(("ff", "mf", "rf", "lf", "th")):
        if short.startswith(f):
            return k
    return 5
