"""The primitive action a^p = s(J | o, b, t = 0.005) (paper eq. "initial gf objective"), as the
residual policy consumes it: a joint-space direction in [-1, 1].

Post-processing (:func:`score_to_action`), exactly:
  1. s is the score on normalised joints. A normalised step d_n is the radian step
     d_n * (upper - lower) / 2, so the direction in radians is d = s * (upper - lower) / 2.
  2. a^p = d / max_j |d_j| (max-abs floored at 1e-12): the largest joint moves by exactly +-1 and the
     score's magnitude (which grows like 1/std(t)^2 near the data) does not leak into the action.

For ``joint_encoding="sincos36"`` (the released network) s is first mapped from the 36-D sin/cos
state to the 18 normalised joints by the chain rule (:meth:`ScoreNet.joint_score`).

Two entry points: :func:`primitive_action` (eager, any batch) and :class:`PrimitivePolicy`, the
policy-loop path: it checks inputs in numpy, reuses the cloud grouping per cloud, folds the trunk's
constant inputs into biases and runs frozen TorchScript traces at batch 1; optionally it caches the
object encoding between ticks (``encoder_cache``). Latencies: bench/bench_score.py.
"""

from __future__ import annotations

import copy
import warnings

import numpy as np
import torch
from torch import nn

from graspgf_drake import hand_description as hd
from graspgf_drake.score.pointnet2 import Groups, gather
from graspgf_drake.score.score_net import N_JOINTS, PreparedCloud, ScoreNet, project_to_wrist

#: The paper's t for the primitive policy.
PRIMITIVE_T = 0.005
_HALF_RANGE = 0.5 * (hd.ACTUATED_UPPER - hd.ACTUATED_LOWER)


def score_to_action(score_n: torch.Tensor, half_range: torch.Tensor | None = None) -> torch.Tensor:
    """Normalised-joint score (B, 18) -> a^p (B, 18) in [-1, 1] (steps 1 and 2 of the module doc)."""
    if half_range is None:
        half_range = torch.as_tensor(_HALF_RANGE, dtype=score_n.dtype, device=score_n.device)
    d = score_n * half_range
    return d / d.abs().amax(dim=-1, keepdim=True).clamp_min(1e-12)


def _batch_np(x, dim: int, name: str) -> np.ndarray:
    a = x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != dim:
        raise ValueError(f"{name}: expected shape ({dim},) or (B, {dim}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    return a.astype(np.float32, copy=False)


def _inputs(joints_rad, wrist_pos, wrist_quat):
    q = _batch_np(joints_rad, N_JOINTS, "joints_rad")
    pos = _batch_np(wrist_pos, 3, "wrist_pos")
    quat = _batch_np(wrist_quat, 4, "wrist_quat")
    b = q.shape[0]
    if pos.shape[0] != b or quat.shape[0] != b:
        if pos.shape[0] == 1 and quat.shape[0] == 1:
            pos, quat = np.repeat(pos, b, 0), np.repeat(quat, b, 0)
        else:
            raise ValueError(f"wrist_pos/wrist_quat: batch {pos.shape[0]}/{quat.shape[0]} does not match "
                             f"joints_rad batch {b}")
    return hd.normalise_joints(q).astype(np.float32), pos, quat


@torch.inference_mode()
def primitive_action(model: ScoreNet, joints_rad, cloud, wrist_pos, wrist_quat, t: float = PRIMITIVE_T):
    """a^p (B, 18) in [-1, 1] from joints in radians (18,)/(B, 18), a cloud (N, 3)/(1 or B, N, 3) in a
    frame F (O or W) or a :class:`PreparedCloud`, and the wrist pose in F (wxyz quaternion).
    numpy in -> numpy float64 out; torch in -> torch out (on the model's device)."""
    as_torch = isinstance(joints_rad, torch.Tensor)
    qn, pos, quat = _inputs(joints_rad, wrist_pos, wrist_quat)
    dev = model.device
    cond = model.encode(model.prepared(cloud), torch.from_numpy(pos).to(dev), torch.from_numpy(quat).to(dev))
    tt = torch.full((qn.shape[0],), float(t), device=dev)
    a = score_to_action(model.joint_score(torch.from_numpy(qn).to(dev), tt, cond))
    return a if as_torch else a.double().cpu().numpy()


class _Encode(nn.Module):
    """Wrist-frame projection + PointNet++ on pre-grouped points -> the trunk's condition biases
    (see :class:`_Trunk`); traced at batch 1."""

    def __init__(self, model: ScoreNet, trunk: "_Trunk", bf16: bool = False):
        super().__init__()
        self.encoder = copy.deepcopy(model.encoder).to(torch.bfloat16) if bf16 else model.encoder
        self.bf16 = bf16
        self.trunk = trunk

    def forward(self, pts, pos, quat, centres: list[torch.Tensor], neighbours: list[torch.Tensor]):
        groups = Groups(pts.new_zeros(0, dtype=torch.long), centres, neighbours)
        p = project_to_wrist(pts, pos, quat)
        if self.bf16:
            p = p.to(torch.bfloat16)
        cond = self.encoder.forward_subsampled(p, groups).float()
        return self.trunk.condition_biases(cond)


class _Trunk(nn.Module):
    """The score trunk at the fixed t with the constant inputs folded in (exact up to rounding).

    The first trunk layer sees [cond, joint feature, time feature]: its output is
    W_j jf + (W_c cond + W_t tf + b). tf is a constant (t is fixed), and cond is constant while the
    wrist pose is (or, with the encoder cache, while it moves less than the tolerance), so the bracket
    is computed once per condition (:meth:`condition_biases`) and a tick costs only the joint branch
    and the 1024 x 1024 layers. The same holds for the released trunk's second MLP, which sees
    [h, cond, tf]."""

    def __init__(self, model: ScoreNet, t: float):
        super().__init__()
        cfg = model.cfg
        self.model = model
        self.sincos36 = cfg.joint_encoding == "sincos36"
        self.sincos = cfg.joint_encoding == "sincos"
        tt = torch.full((1,), float(t), device=model.device)
        with torch.no_grad():
            tf = model.time_embed(tt)                                    # (1, time_dim)
            std = model.sde.std(tt)
        c, j = cfg.pointnet.out_dim, cfg.joint_dim
        w0 = model.fusion[0].weight.detach()
        self.register_buffer("w0_joint", w0[:, c:c + j].contiguous())
        self.register_buffer("w0_cond", w0[:, :c].contiguous())
        self.register_buffer("b0_const", (tf @ w0[:, c + j:].T + model.fusion[0].bias.detach())[0])
        self.rest0 = nn.Sequential(*list(model.fusion)[1:])
        if model.fusion2 is not None:
            h = cfg.fusion[-1]
            w2 = model.fusion2[0].weight.detach()
            self.register_buffer("w2_h", w2[:, :h].contiguous())
            self.register_buffer("w2_cond", w2[:, h:h + c].contiguous())
            self.register_buffer("b2_const", (tf @ w2[:, h + c:].T + model.fusion2[0].bias.detach())[0])
            self.rest2 = nn.Sequential(*list(model.fusion2)[1:])
        else:
            self.rest2 = None
        self.inv_std = float(1.0 / std)
        self.register_buffer("half_range", torch.as_tensor(_HALF_RANGE, dtype=torch.float32, device=model.device))

    def condition_biases(self, cond: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, cond_dim) -> the first-layer biases of MLP1 and (released) MLP2, (B, width) each."""
        b0 = cond @ self.w0_cond.T + self.b0_const
        b2 = cond @ self.w2_cond.T + self.b2_const if self.rest2 is not None else b0[:, :0]
        return b0, b2

    def forward(self, qn: torch.Tensor, b0: torch.Tensor, b2: torch.Tensor) -> torch.Tensor:
        j = qn
        if self.sincos36:
            j = torch.stack([torch.sin(qn), torch.cos(qn)], dim=-1).reshape(qn.shape[0], -1)
        elif self.sincos:
            j = torch.cat([j, torch.sin(torch.pi * j), torch.cos(torch.pi * j)], dim=-1)
        h = self.rest0(self.model.joint_mlp(j) @ self.w0_joint.T + b0)
        if self.rest2 is not None:
            h = self.rest2(h @ self.w2_h.T + b2)
        s = h * self.inv_std
        if self.sincos36:
            s = s.reshape(s.shape[0], -1, 2)
            s = torch.cos(qn) * s[..., 0] - torch.sin(qn) * s[..., 1]
        return score_to_action(s, self.half_range)


def rotation_angle(q1: np.ndarray, q2: np.ndarray) -> float:
    """Angle (rad) of the rotation between two unit quaternions (wxyz)."""
    d = abs(float(np.dot(q1, q2)) / max(float(np.linalg.norm(q1) * np.linalg.norm(q2)), 1e-12))
    return 2.0 * float(np.arccos(min(1.0, d)))


class PrimitivePolicy:
    """Callable a^p for the policy loop (same inputs/outputs as :func:`primitive_action`).

    Exact speed-ups, always on: the cloud grouping is computed once per cloud; the trunk's constant
    inputs (the time feature at the fixed t, and the condition per call) are folded into biases
    (:class:`_Trunk`); at batch 1 the encoder and the trunk run as frozen TorchScript traces (larger
    batches run eagerly, where the trace was measured slower).

    Approximate, off by default: ``encoder_cache=(pos_tol_m, rot_tol_rad)`` keeps the batch-1 object
    encoding of the last wrist pose at which it was computed and reuses it while the wrist stays
    within ``pos_tol_m`` (Euclidean) and ``rot_tol_rad`` (rotation angle) of that pose and the cloud
    is the same; only the joint branch and trunk run then. The object cloud is fixed per episode in W
    but moves in the wrist frame, so this is an approximation whose cost bench/bench_score.py
    measures (cosine of a^p with and without the cache along wrist trajectories). ``hits``/``misses``
    count its use. ``encoder_bf16=True`` runs the PointNet++ encoder in bfloat16 (about 2x faster on
    CPUs with AMX/AVX-512 bf16; the trunk stays fp32, where bf16 GEMVs were slower); also approximate.

    The traces freeze the weights: build a new PrimitivePolicy after loading or training a model.
    ``jit=False`` (or a failed trace, with a warning) runs the same computation eagerly.
    """

    def __init__(self, model: ScoreNet, t: float = PRIMITIVE_T, jit: bool = True,
                 encoder_cache: tuple[float, float] | None = None, encoder_bf16: bool = False):
        self.model = model.eval()
        self.t = float(t)
        self.jit = jit
        if encoder_cache is not None:
            tp, tr = (float(v) for v in encoder_cache)
            if not (tp >= 0 and tr >= 0):
                raise ValueError(f"encoder_cache: tolerances must be >= 0, got {encoder_cache}")
            encoder_cache = (tp, tr)
        self.encoder_cache = encoder_cache
        with torch.no_grad():
            self._trunk = _Trunk(self.model, self.t).to(model.device).eval()
        self._encode = _Encode(self.model, self._trunk, bf16=encoder_bf16).eval()
        self._traced: dict[str, torch.jit.ScriptModule] = {}
        self._cache: tuple | None = None   # (PreparedCloud, pos (3,), quat (4,), biases)
        self.hits = self.misses = 0

    def reset_cache(self) -> None:
        """Forget the cached object encoding (e.g. at the start of an episode)."""
        self._cache = None

    def _pts(self, prep: PreparedCloud, b: int) -> tuple[torch.Tensor, list, list]:
        g = prep.groups
        pts = gather(prep.cloud, g.subsample)
        cs, ns = list(g.centres), list(g.neighbours)
        if pts.shape[0] == 1 and b > 1:
            pts = pts.expand(b, -1, -1)
            cs, ns = [c.expand(b, -1) for c in cs], [n.expand(b, -1, -1) for n in ns]
        elif pts.shape[0] != b:
            raise ValueError(f"cloud: batch {pts.shape[0]} does not match joints_rad batch {b}")
        return pts, cs, ns

    def _fn(self, name: str, module: nn.Module, args):
        """``module``, or its frozen trace at batch 1 (built on first use and checked against eager)."""
        if not self.jit or args[0].shape[0] > 1:  # the trace only pays off at batch 1 (bench_score.py)
            return module
        key = f"{name}:{args[0].is_contiguous()}"
        fn = self._traced.get(key)
        if fn is None:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    fn = torch.jit.freeze(torch.jit.trace(module, args, check_trace=False).eval())
                ref, got = module(*args), fn(*args)
                ref = ref if isinstance(ref, tuple) else (ref,)
                got = got if isinstance(got, tuple) else (got,)
                if not all(torch.allclose(g, r, atol=1e-5, rtol=1e-4) for g, r in zip(got, ref)):
                    raise RuntimeError(f"traced {name} disagrees with the eager one")
            except Exception as e:  # noqa: BLE001 - any tracing failure falls back to eager
                warnings.warn(f"PrimitivePolicy: TorchScript trace failed ({e}); running eagerly")
                self.jit = False
                return module
            self._traced[key] = fn
        return fn

    def _biases(self, prep: PreparedCloud, pos: np.ndarray, quat: np.ndarray, b: int):
        dev = self.model.device
        tol = self.encoder_cache
        if tol is not None and b == 1 and self._cache is not None:
            c_prep, c_pos, c_quat, biases = self._cache
            if (c_prep is prep and float(np.linalg.norm(pos[0] - c_pos)) <= tol[0]
                    and rotation_angle(quat[0], c_quat) <= tol[1]):
                self.hits += 1
                return biases
        pts, cs, ns = self._pts(prep, b)
        args = (pts, torch.from_numpy(pos).to(dev), torch.from_numpy(quat).to(dev), cs, ns)
        biases = self._fn("encode", self._encode, args)(*args)
        if tol is not None and b == 1:
            self.misses += 1
            self._cache = (prep, pos[0].copy(), quat[0].copy(), biases)
        return biases

    @torch.inference_mode()
    def __call__(self, joints_rad, cloud, wrist_pos, wrist_quat):
        as_torch = isinstance(joints_rad, torch.Tensor)
        qn, pos, quat = _inputs(joints_rad, wrist_pos, wrist_quat)
        prep = self.model.prepared(cloud)
        b0, b2 = self._biases(prep, pos, quat, qn.shape[0])
        args = (torch.from_numpy(qn).to(self.model.device), b0, b2)
        a = self._fn("trunk", self._trunk, args)(*args)
        return a if as_torch else a.double().cpu().numpy()
