"""Grasp synthesis by annealed, Metropolis-adjusted gradient steps on the grasp energy (DexGraspNet).

Each candidate is (wrist position, 6D wrist rotation, 18 actuated joints) plus the indices of
``n_contact`` contact candidates on the hand. A step moves the pose along the RMS-normalised energy
gradient, re-draws each contact index with some probability, and keeps the move with probability
min(1, exp(-(E_new - E) / T)); the step size and the temperature T decay geometrically. The
initialisation puts the palm on an inflated convex hull of the object, facing it, as a person would
approach: from above or the side, never from below the table, with the wrist above the table.

Threads: this module never calls ``torch.set_num_threads``; the caller's setting is used.
Determinism: every random draw comes from ``seed`` (numpy for the start, a torch Generator after).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import trimesh

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps.energy import ENERGY_TERMS, EnergyWeights, ObjectField, grasp_energy, table_energy
from graspgf_drake.grasps.hand_kinematics import HandKinematics, matrix_to_quat, matrix_to_rot6d, rot6d_to_matrix

#: Rows of ``GraspCandidates.history``' columns.
HISTORY_TERMS = ENERGY_TERMS + ("total",)


def default_joint_mean() -> np.ndarray:
    """Mean initial joints: fingers gently curled, thumb opposed (DexGraspNet's mean pose, our joints)."""
    q = np.zeros(len(hd.ACTUATED_JOINTS))
    for f in hd.FINGERS:
        q[hd.ACTUATED_JOINTS.index(hd.PREFIX + f + "J3")] = 0.2
        q[hd.ACTUATED_JOINTS.index(hd.PREFIX + f + "J2")] = 0.3
    q[hd.ACTUATED_JOINTS.index(hd.PREFIX + "THJ4")] = 1.0
    return np.clip(q, hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)


@dataclass(frozen=True)
class SynthesisConfig:
    """Everything that shapes the search; defaults tuned for 200-600 iterations on 5-10 cm objects."""

    weights: EnergyWeights = EnergyWeights()
    n_contact: int = 4
    # Annealing. DexGraspNet: step 0.005 decayed every 50 its, T0 18 decayed every 30, 0.95, switch
    # 0.5, over 6000 its. For 400 its a lower temperature (T0 18 accepted 85% of the moves and
    # ended ~1.8x higher in total energy on a 6 cm cylinder), larger steps and fewer switches work better.
    step_size: float = 0.01
    stepsize_period: int = 40
    starting_temperature: float = 2.0
    temperature_decay: float = 0.95
    annealing_period: int = 20
    switch_probability: float = 0.3
    rms_mu: float = 0.98
    # Initialisation.
    hull_inflation: float = 0.02          # m, the palm starts on the convex hull grown by this
    palm_distance: tuple[float, float] = (0.0, 0.02)   # m, extra distance of the palm beyond that
    palm_anchor: tuple[float, float, float] = (0.0, -0.013, 0.09)   # point of rh_wrist put there
    max_tilt_deg: float = 30.0            # approach direction deviates from the hull normal by <= this
    joint_mean: tuple[float, ...] = field(default_factory=lambda: tuple(default_joint_mean()))
    joint_jitter: float = 0.1             # std as a fraction of each joint's range
    # Reachability of a person's approach (world z up; the table is at z = table_z).
    max_approach_up: float = 0.2          # z of the approach direction (palm normal); > 0 is from below
    min_forearm_z: float = -0.2           # z of the forearm direction (-z of rh_wrist)
    min_wrist_height: float = 0.03        # wrist origin at least this above the table
    max_init_rounds: int = 50
    # Object representation.
    sdf_resolution: int = 64
    sdf_margin: float = 0.04
    n_object_points: int = 512
    dtype: torch.dtype = torch.float32


@dataclass
class GraspCandidates:
    """Synthesised grasps in the object frame O; angles in radians, quaternions [w, x, y, z]."""

    joints: np.ndarray            # (B, 18) ACTUATED_JOINTS order, clipped to the limits
    wrist_pos: np.ndarray         # (B, 3)
    wrist_quat: np.ndarray        # (B, 4)
    contact_indices: np.ndarray   # (B, n_contact) into HandKinematics' contact candidates
    energies: dict[str, np.ndarray]          # final, per term and 'total', (B,), at the returned pose
    initial_energies: dict[str, np.ndarray]  # same at the initial pose
    history: np.ndarray           # (n_iters, len(HISTORY_TERMS)) batch means after each iteration
    table_z: float
    acceptance_rate: float

    @property
    def wrist_pose(self) -> np.ndarray:
        """(B, 7) [x, y, z, qw, qx, qy, qz], the project's pose layout."""
        return np.concatenate([self.wrist_pos, self.wrist_quat], axis=1)

    def good_mask(self, max_dis: float = 0.01, max_pen: float = 1e-3) -> np.ndarray:
        """Candidates whose contacts touch (E_dis < max_dis m summed) and that barely penetrate."""
        return (self.energies["dis"] < max_dis) & (self.energies["pen"] < max_pen)


# ----------------------------------------------------------------------------------------------
# Initialisation
# ----------------------------------------------------------------------------------------------
def _random_perpendicular(a: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Unit vectors (N, 3) perpendicular to unit vectors a (N, 3), uniformly random about a."""
    helper = np.where(np.abs(a[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(a, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(a, u)
    phi = rng.uniform(0.0, 2 * np.pi, size=(len(a), 1))
    return np.cos(phi) * u + np.sin(phi) * v


def _sample_start_poses(mesh: trimesh.Trimesh, n: int, cfg: SynthesisConfig, rng: np.random.Generator
                        ) -> tuple[np.ndarray, np.ndarray]:
    """n wrist positions (n, 3) and rotations (n, 3, 3), palm on the inflated hull facing the object."""
    hull = mesh.convex_hull
    v = hull.vertices - hull.centroid
    inflated = trimesh.Trimesh(hull.vertices + cfg.hull_inflation * v / np.linalg.norm(v, axis=1, keepdims=True),
                               hull.faces).convex_hull
    p, _ = trimesh.sample.sample_surface(inflated, n, seed=int(rng.integers(2**31)))
    closest, _, _ = hull.nearest.on_surface(p)
    a = closest - p
    a /= np.linalg.norm(a, axis=1, keepdims=True)                     # approach: into the object
    tilt = np.deg2rad(cfg.max_tilt_deg) * np.sqrt(rng.uniform(size=(n, 1)))   # uniform on the cap
    a = np.cos(tilt) * a + np.sin(tilt) * _random_perpendicular(a, rng)
    z = _random_perpendicular(a, rng)                                  # fingers: random roll
    y = -a                                                             # the palm faces -y
    x = np.cross(y, z)
    rot = np.stack([x, y, z], axis=-1)
    anchor = p - rng.uniform(*cfg.palm_distance, size=(n, 1)) * a
    return anchor - rot @ np.asarray(cfg.palm_anchor), rot


def sample_initial_poses(hand: HandKinematics, mesh: trimesh.Trimesh, table_z: float, n: int,
                        cfg: SynthesisConfig, rng: np.random.Generator
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rejection-sample n reachable start poses: wrist positions (n, 3), rotations (n, 3, 3), joints (n, 18)."""
    lo, hi = hd.ACTUATED_LOWER, hd.ACTUATED_UPPER
    mean = np.asarray(cfg.joint_mean, dtype=float)
    if mean.shape != lo.shape:
        raise ValueError(f"joint_mean must have {len(lo)} entries, got {mean.shape}")
    keep_pos, keep_rot, keep_q = [], [], []
    found = 0
    for _ in range(cfg.max_init_rounds):
        m = max(4 * (n - found), 16)
        pos, rot = _sample_start_poses(mesh, m, cfg, rng)
        q = np.clip(mean + cfg.joint_jitter * (hi - lo) * rng.standard_normal((m, len(lo))), lo, hi)
        ok = (-rot[:, 2, 1] <= cfg.max_approach_up) & (-rot[:, 2, 2] >= cfg.min_forearm_z)
        ok &= pos[:, 2] >= table_z + cfg.min_wrist_height
        with torch.no_grad():
            t = dict(dtype=hand.dtype, device=hand.device)
            state = hand(torch.tensor(pos, **t), torch.tensor(rot, **t), torch.tensor(q, **t))
            ok &= (table_energy(hand, state, table_z) == 0).cpu().numpy()
        keep_pos.append(pos[ok]), keep_rot.append(rot[ok]), keep_q.append(q[ok])
        found += int(ok.sum())
        if found >= n:
            break
    if found == 0:
        height = mesh.bounds[1, 2] - max(mesh.bounds[0, 2], table_z)
        raise RuntimeError(f"no reachable start pose in {cfg.max_init_rounds} rounds: every sampled palm pose "
                           f"put the hand into the table; the object stands {100 * height:.1f} cm above it "
                           f"(mesh z {mesh.bounds[0, 2]:.4f} to {mesh.bounds[1, 2]:.4f} m, table at {table_z:.4f} m)"
                           + (": too flat for this hand's approach" if height < 0.02 else ""))
    pos, rot, q = np.concatenate(keep_pos), np.concatenate(keep_rot), np.concatenate(keep_q)
    if found < n:
        # Flat objects leave few collision-free approaches: repeat the ones found (the annealed
        # noisy optimisation spreads the copies) rather than give up on the object.
        pick = np.concatenate([np.arange(found), rng.integers(0, found, n - found)])
        pos, rot, q = pos[pick], rot[pick], q[pick]
    return pos[:n], rot[:n], q[:n]


# ----------------------------------------------------------------------------------------------
# Optimisation
# ----------------------------------------------------------------------------------------------
def synthesize_grasps(mesh: trimesh.Trimesh, table_z: float, n_candidates: int, n_iters: int = 400,
                      seed: int = 0, config: SynthesisConfig = SynthesisConfig(),
                      hand: HandKinematics | None = None, obj: ObjectField | None = None) -> GraspCandidates:
    """Synthesise ``n_candidates`` grasps of ``mesh`` (object frame, COM at the origin) over a table at
    z = ``table_z``. ``hand`` / ``obj`` may be passed to reuse a model or a precomputed field."""
    if not isinstance(mesh, trimesh.Trimesh):
        raise TypeError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    if n_candidates < 1 or n_iters < 1:
        raise ValueError(f"n_candidates and n_iters must be >= 1, got {n_candidates}, {n_iters}")
    if mesh.bounds[0, 2] < table_z - 1e-3:
        raise ValueError(f"mesh reaches z={mesh.bounds[0, 2]:.4f}, below the table at table_z={table_z}")
    cfg = config
    hand = hand or HandKinematics(dtype=cfg.dtype)
    if hand.dtype != cfg.dtype:
        raise ValueError(f"hand model dtype {hand.dtype} differs from config.dtype {cfg.dtype}")
    obj = obj or ObjectField.from_mesh(mesh, resolution=cfg.sdf_resolution, margin=cfg.sdf_margin,
                                       n_cloud=cfg.n_object_points, seed=seed, dtype=cfg.dtype)
    rng = np.random.default_rng(seed)
    gen = torch.Generator(device=hand.device).manual_seed(seed)
    t = dict(dtype=cfg.dtype, device=hand.device)

    pos, rot, q = sample_initial_poses(hand, mesh, table_z, n_candidates, cfg, rng)
    x = torch.cat([torch.tensor(pos, **t), matrix_to_rot6d(torch.tensor(rot, **t)), torch.tensor(q, **t)], dim=1)
    n_cand = hand.n_contact_candidates
    idx = torch.randint(n_cand, (n_candidates, cfg.n_contact), generator=gen, device=hand.device)

    def evaluate(x_, idx_, with_grad=True):
        x_ = x_.detach().requires_grad_(with_grad)
        with torch.set_grad_enabled(with_grad):
            state = hand(x_[:, :3], x_[:, 3:9], x_[:, 9:])
            terms = grasp_energy(hand, state, x_[:, 9:], idx_, obj, table_z, cfg.weights)
            grad = torch.autograd.grad(terms["total"].sum(), x_)[0] if with_grad else None
        return {k: v.detach() for k, v in terms.items()}, grad

    terms, grad = evaluate(x, idx)
    initial = {k: v.cpu().numpy().astype(float) for k, v in terms.items()}
    rms = torch.zeros(x.shape[1], **t)
    history = np.zeros((n_iters, len(HISTORY_TERMS)))
    accepted = 0
    for it in range(n_iters):
        step = cfg.step_size * cfg.temperature_decay ** (it // cfg.stepsize_period)
        temperature = cfg.starting_temperature * cfg.temperature_decay ** (it // cfg.annealing_period)
        # DexGraspNet's normaliser: mostly the current batch RMS of each coordinate's gradient.
        rms = cfg.rms_mu * (grad * grad).mean(0) + (1 - cfg.rms_mu) * rms
        x_new = x - step * grad / (rms.sqrt() + 1e-6)
        switch = torch.rand(idx.shape, generator=gen, device=hand.device) < cfg.switch_probability
        idx_new = torch.where(switch, torch.randint(n_cand, idx.shape, generator=gen, device=hand.device), idx)
        terms_new, grad_new = evaluate(x_new, idx_new)
        u = torch.rand(n_candidates, generator=gen, device=hand.device)
        accept = u < torch.exp((terms["total"] - terms_new["total"]) / temperature)
        accepted += int(accept.sum())
        x = torch.where(accept[:, None], x_new, x)
        idx = torch.where(accept[:, None], idx_new, idx)
        grad = torch.where(accept[:, None], grad_new, grad)
        terms = {k: torch.where(accept, terms_new[k], terms[k]) for k in terms}
        history[it] = [float(terms[k].mean()) for k in HISTORY_TERMS]

    x = x.detach()
    x[:, 9:] = torch.maximum(torch.minimum(x[:, 9:], hand.upper), hand.lower)
    final, _ = evaluate(x, idx, with_grad=False)
    rot = rot6d_to_matrix(x[:, 3:9]).cpu().numpy().astype(float)
    return GraspCandidates(
        joints=x[:, 9:].cpu().numpy().astype(float),
        wrist_pos=x[:, :3].cpu().numpy().astype(float),
        wrist_quat=matrix_to_quat(rot),
        contact_indices=idx.cpu().numpy(),
        energies={k: v.cpu().numpy().astype(float) for k, v in final.items()},
        initial_energies=initial,
        history=history,
        table_z=float(table_z),
        acceptance_rate=accepted / (n_iters * n_candidates),
    )
