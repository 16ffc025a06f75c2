"""The variance-preserving (VP) SDE of GraspGF and its denoising score-matching loss.

Follows Song et al., "Score-Based Generative Modeling through SDEs" (score_sde), with the paper's
hyper-parameters beta_min = 0.1, beta_max = 10, T = 1, eps = 1e-5. The forward SDE
``dx = -0.5 beta(t) x dt + sqrt(beta(t)) dw`` with ``beta(t) = beta_min + t (beta_max - beta_min)``
has the Gaussian marginal ``x_t | x_0 ~ N(mean_coeff(t) x_0, std(t)^2 I)``:

    mean_coeff(t) = exp(-0.25 t^2 (beta_max - beta_min) - 0.5 t beta_min)
    std(t)        = sqrt(1 - exp(-0.5 t^2 (beta_max - beta_min) - t beta_min))

(The paper prints sigma(t) without the square root; the square root is the true VP marginal std.)
The data x are normalised joints in (-1, 1).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

ScoreFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


@dataclass(frozen=True)
class VPSDE:
    """VP SDE coefficients; every method takes ``t`` as a tensor of any shape and broadcasts."""

    beta_min: float = 0.1
    beta_max: float = 10.0
    T: float = 1.0
    eps: float = 1e-5

    def beta(self, t: torch.Tensor) -> torch.Tensor:
        return self.beta_min + t * (self.beta_max - self.beta_min)

    def _log_mean_coeff(self, t: torch.Tensor) -> torch.Tensor:
        return -0.25 * t**2 * (self.beta_max - self.beta_min) - 0.5 * t * self.beta_min

    def mean_coeff(self, t: torch.Tensor) -> torch.Tensor:
        return torch.exp(self._log_mean_coeff(t))

    def std(self, t: torch.Tensor) -> torch.Tensor:
        # 1 - exp(2 log m) computed with expm1 so small t keeps its precision.
        return torch.sqrt(-torch.expm1(2.0 * self._log_mean_coeff(t)))

    def marginal(self, x0: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std of x_t | x_0 for a batch: x0 (B, D), t (B,) -> (B, D), (B, 1)."""
        return self.mean_coeff(t)[:, None] * x0, self.std(t)[:, None]

    def drift(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return -0.5 * self.beta(t)[:, None] * x

    def diffusion(self, t: torch.Tensor) -> torch.Tensor:
        return torch.sqrt(self.beta(t))

    def sample_t(self, n: int, generator: torch.Generator | None = None, device="cpu") -> torch.Tensor:
        """t ~ U(eps, T), drawn from ``generator`` so training is reproducible."""
        u = torch.rand(n, generator=generator, device=generator.device if generator is not None else device)
        return (u * (self.T - self.eps) + self.eps).to(device)


def dsm_loss(score_fn: ScoreFn, x0: torch.Tensor, sde: VPSDE, generator: torch.Generator | None = None,
             t: torch.Tensor | None = None) -> torch.Tensor:
    """Denoising score-matching loss with lambda(t) = std(t)^2, averaged over the batch.

    With x_t = mean_coeff(t) x0 + std(t) z, the regression target (mean x0 - x_t) / std^2 equals
    -z / std, so ``lambda(t) || s - target ||^2 = || std(t) s(x_t, t) + z ||^2`` (summed over the D
    dimensions). ``score_fn(x_t, t)`` returns the score (B, D). ``t`` may be given (B,) for
    evaluation at fixed noise levels; otherwise it is drawn from U(eps, 1) with ``generator``.
    """
    if x0.ndim != 2:
        raise ValueError(f"dsm_loss: x0 must have shape (B, D), got {tuple(x0.shape)}")
    b = x0.shape[0]
    if t is None:
        t = sde.sample_t(b, generator, device=x0.device)
    gen_device = generator.device if generator is not None else x0.device
    z = torch.randn(x0.shape, generator=generator, device=gen_device, dtype=x0.dtype).to(x0.device)
    mean, std = sde.marginal(x0, t)
    xt = mean + std * z
    score = score_fn(xt, t)
    return torch.sum((std * score + z) ** 2, dim=1).mean()
