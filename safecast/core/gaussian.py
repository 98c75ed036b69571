"""The bivariate Gaussian of every decoded step, ``(μx, μy, σx, σy, ρ)`` (paper Eq. decoder),
shared by the losses and the calibration metrics."""

from __future__ import annotations

import math

import torch
from torch import Tensor

LOG_2PI = math.log(2.0 * math.pi)


def bivariate_nll(pred: Tensor, target: Tensor) -> Tensor:
    """Per-point negative log-likelihood of ``target [..., 2]`` under
    ``pred [..., 5] = (μx, μy, σx, σy, ρ)``:

    ``log 2π + log σx + log σy + ½ log(1 − ρ²) + (zx² + zy² − 2ρ zx zy) / (2 (1 − ρ²))``,
    ``z = (target − μ) / σ``. Returns ``[...]``.
    """
    mu, sigma, rho = pred[..., :2], pred[..., 2:4], pred[..., 4]
    z = (target - mu) / sigma
    one_m_rho2 = 1.0 - rho.square()
    quad = (z.square().sum(-1) - 2.0 * rho * z[..., 0] * z[..., 1]) / (2.0 * one_m_rho2)
    return LOG_2PI + sigma.log().sum(-1) + 0.5 * torch.log(one_m_rho2) + quad
