"""Drawing grasp joints from the learned conditional distribution p(J | o, b).

The primitive policy only needs the score at t = 0.005, but sampling full grasps is how one checks
what the network has learnt (and gives goal poses for baselines). Samplers, all from x_1 ~ N(0, I)
at t = 1 down to t = eps (score_sde's sampling eps 1e-3), on normalised joints:

* ``"ode"``: probability-flow ODE dx/dt = -0.5 beta(t) (x + s(x, t)), explicit Euler, ``steps`` steps.
* ``"rk45"``: the same ODE with scipy's adaptive RK45 (``steps`` is ignored; rtol = atol = 1e-5).
* ``"sde"``: reverse-time SDE, Euler-Maruyama, with a last noise-free step (score_sde's
  "reverse diffusion" predictor, no corrector).

The condition (cloud, wrist pose) is encoded once and shared by the n samples. The samplers run in the
model's state space (the 36-D sin/cos of the joints for ``joint_encoding="sincos36"``, mapped back
by atan2 at the end, as the released code does). Results are clipped to the normalised range
[-1, 1] and returned in radians.
"""

from __future__ import annotations

import numpy as np
import torch

from graspgf_drake import hand_description as hd
from graspgf_drake.score.score_net import ScoreNet

METHODS = ("ode", "rk45", "sde")


def _t(x, dev) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, np.float32) if not isinstance(x, torch.Tensor) else x,
                           dtype=torch.float32, device=dev)


@torch.no_grad()
def sample_normalised(model: ScoreNet, cloud, wrist_pos, wrist_quat, n: int = 16, steps: int = 200,
                      seed: int = 0, method: str = "ode", eps: float = 1e-3) -> torch.Tensor:
    """(n, 18) normalised joints in [-1, 1] for one condition: cloud (N, 3) and wrist pose in one frame."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if n < 1 or steps < 1:
        raise ValueError(f"n and steps must be >= 1, got n={n}, steps={steps}")
    model = model.eval()
    dev = model.device
    pos = _t(wrist_pos, dev).reshape(1, 3)
    quat = _t(wrist_quat, dev).reshape(1, 4)
    cond = model.encode(model.prepared(cloud), pos, quat).expand(n, -1)
    sde = model.sde
    gen = torch.Generator().manual_seed(int(seed))
    d = model.state_dim
    x = torch.randn(n, d, generator=gen).to(dev)

    def score(x, t: float):
        return model(x, torch.full((n,), t, device=dev), cond)

    if method == "rk45":
        from scipy.integrate import solve_ivp

        def f(t, y):
            xt = torch.as_tensor(y, dtype=torch.float32, device=dev).reshape(n, d)
            tt = torch.full((n,), float(t), device=dev)
            dx = -0.5 * sde.beta(tt)[:, None] * (xt + score(xt, float(t)))
            return dx.cpu().numpy().reshape(-1).astype(np.float64)

        sol = solve_ivp(f, (sde.T, eps), x.cpu().numpy().reshape(-1).astype(np.float64), rtol=1e-5, atol=1e-5,
                        method="RK45")
        x = torch.as_tensor(sol.y[:, -1], dtype=torch.float32, device=dev).reshape(n, d)
    else:
        ts = torch.linspace(sde.T, eps, steps + 1).tolist()
        for i in range(steps):
            t, dt = ts[i], ts[i + 1] - ts[i]  # dt < 0
            tt = torch.full((n,), t, device=dev)
            beta = sde.beta(tt)[:, None]
            s = score(x, t)
            if method == "ode":
                x = x + (-0.5 * beta * (x + s)) * dt
            else:
                x = x + (-0.5 * beta * x - beta * s) * dt
                if i < steps - 1:
                    x = x + torch.sqrt(beta * -dt) * torch.randn(n, d, generator=gen).to(dev)
    if not torch.isfinite(x).all():
        raise FloatingPointError("sampler diverged (non-finite joints); try more steps or method='rk45'")
    return model.to_joints(x).clamp(-1.0, 1.0)


def sample_joints(model: ScoreNet, cloud_O, wrist_pos, wrist_quat, n: int = 16, steps: int = 200, seed: int = 0,
                  method: str = "ode") -> np.ndarray:
    """(n, 18) grasp joints in radians for the cloud in O and the wrist pose in O (wxyz)."""
    x = sample_normalised(model, cloud_O, wrist_pos, wrist_quat, n, steps, seed, method)
    return hd.denormalise_joints(x.double().cpu().numpy())
