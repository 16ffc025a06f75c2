"""The primitive action a^p = s(J | o, b, t = 0.005) (paper eq. "initial gf objective"), as the
residual policy consumes it: a joint-space direction in [-1, 1].

Post-processing (:func:`score_to_action`), exactly:
  1. s is the score on normalised joints. A normalised step d_n is the radian step
     d_n * (upper - lower) / 2, so the direction in radians is d = s * (upper - lower) / 2.
  2. a^p = d / max_j |d_j| (max-abs floored at 1e-12): the largest joint moves by exactly +-1 and the
     score's magnitude (which grows like 1/std(t)^2 near the data) does not leak into the action.

Two entry points: :func:`primitive_action` (eager, any batch) and :class:`PrimitivePolicy`, the
policy-loop path: it checks inputs in numpy, reuses the cloud grouping per cloud and runs a frozen
TorchScript trace at batch 1 (~1.4x faster than eager on one CPU core; larger batches run eagerly,
where the trace was measured slower).
"""

from __future__ import annotations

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
    a = score_to_action(model(torch.from_numpy(qn).to(dev), tt, cond))
    return a if as_torch else a.double().cpu().numpy()


class _Head(nn.Module):
    """Wrist-frame projection + encoder + score + post-processing on pre-grouped points; traced."""

    def __init__(self, model: ScoreNet, t: float):
        super().__init__()
        self.model = model
        self.t = float(t)
        self.register_buffer("half_range", torch.as_tensor(_HALF_RANGE, dtype=torch.float32))

    def forward(self, qn, pts, pos, quat, centres: list[torch.Tensor], neighbours: list[torch.Tensor]):
        groups = Groups(pts.new_zeros(0, dtype=torch.long), centres, neighbours)
        cond = self.model.encoder.forward_subsampled(project_to_wrist(pts, pos, quat), groups)
        j = qn
        if self.model.cfg.joint_encoding == "sincos":
            j = torch.cat([j, torch.sin(torch.pi * j), torch.cos(torch.pi * j)], dim=-1)
        tt = torch.full((qn.shape[0],), self.t, device=qn.device)
        h = torch.cat([cond, self.model.joint_mlp(j), self.model.time_embed(tt)], dim=-1)
        return score_to_action(self.model.fusion(h) / self.model.sde.std(tt)[:, None], self.half_range)


class PrimitivePolicy:
    """Callable a^p for the policy loop (same inputs/outputs as :func:`primitive_action`).

    The batch-1 trace freezes the weights: build a new PrimitivePolicy after loading or training a model.
    ``jit=False`` (or a failed trace, with a warning) runs the same computation eagerly.
    """

    def __init__(self, model: ScoreNet, t: float = PRIMITIVE_T, jit: bool = True):
        self.model = model.eval()
        self.t = float(t)
        self.jit = jit
        self._head = _Head(self.model, self.t).to(model.device).eval()
        self._traced: dict[tuple[int, bool], torch.jit.ScriptModule] = {}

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

    def _fn(self, args):
        if not self.jit or args[0].shape[0] > 1:  # the trace only pays off at batch 1 (bench_score.py)
            return self._head
        key = (args[0].shape[0], args[1].is_contiguous())
        fn = self._traced.get(key)
        if fn is None:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    fn = torch.jit.freeze(torch.jit.trace(self._head, args, check_trace=False).eval())
                ref = self._head(*args)
                if not torch.allclose(fn(*args), ref, atol=1e-5, rtol=1e-4):
                    raise RuntimeError("traced head disagrees with the eager one")
            except Exception as e:  # noqa: BLE001 - any tracing failure falls back to eager
                warnings.warn(f"PrimitivePolicy: TorchScript trace failed ({e}); running eagerly")
                self.jit = False
                return self._head
            self._traced[key] = fn
        return fn

    @torch.inference_mode()
    def __call__(self, joints_rad, cloud, wrist_pos, wrist_quat):
        as_torch = isinstance(joints_rad, torch.Tensor)
        qn, pos, quat = _inputs(joints_rad, wrist_pos, wrist_quat)
        dev = self.model.device
        prep = self.model.prepared(cloud)
        pts, cs, ns = self._pts(prep, qn.shape[0])
        args = (torch.from_numpy(qn).to(dev), pts, torch.from_numpy(pos).to(dev), torch.from_numpy(quat).to(dev),
                cs, ns)
        a = self._fn(args)(*args)
        return a if as_torch else a.double().cpu().numpy()
