"""Pointwise layers written out for CPU speed: the same functions as ``F.elu`` and
``nn.Dropout`` within float32 rounding, each measured faster than the ATen kernel it replaces."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn


class _ELU(torch.autograd.Function):
    """``ELU(x) = max(x, exp(min(x, 0)) - 1)``, backward by ATen's own ``elu_backward``."""

    @staticmethod
    def forward(ctx: torch.autograd.function.FunctionCtx, x: Tensor) -> Tensor:
        y = x.clamp(max=0).exp_().sub_(1)
        y = torch.maximum(x, y, out=y)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx: torch.autograd.function.FunctionCtx, grad: Tensor) -> Tensor:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.elu_backward(grad, 1.0, 1.0, 1.0, True, y)


def elu(x: Tensor) -> Tensor:
    """``F.elu(x)`` (α = 1) in four cheap passes: ``e^x - 1 >= x`` for every ``x``, so the
    maximum of ``x`` and ``e^{min(x, 0)} - 1`` is ``x`` above 0 and ``e^x - 1`` below.

    ATen's ELU evaluates ``expm1``, whose vectorised form costs about 4x ``exp`` on CPU: on the
    GAT's projected rows this is 1.8-2.7x faster forward and 1.7-1.9x with the backward at 2
    threads (``python -m benchmarks.bench_pointwise``). ``e^x - 1`` differs from ``expm1`` by
    at most 6e-8 absolute. A graph being exported takes ``F.elu`` (one ONNX operator)."""
    if torch.compiler.is_exporting() or x.device.type != "cpu":
        return F.elu(x)
    return _ELU.apply(x)


class ELU(nn.Module):
    """``nn.ELU()`` through :func:`elu`."""

    def forward(self, x: Tensor) -> Tensor:
        return elu(x)


class Dropout(nn.Module):
    """Inverted dropout whose mask comes from 16-bit random integers.

    Same function as ``nn.Dropout`` (zero with probability ``p``, scale the rest by
    ``1 / (1 - p)``), with ``p`` rounded to a multiple of ``2⁻¹⁶``. Written out for speed: on CPU,
    ``nn.Dropout``'s Bernoulli draw costs about 15 ns per element, the largest single cost of a
    SafeCast training step on highway batches; one 64-bit draw here masks four elements, which
    makes the whole dropout about 3x cheaper.
    """

    def __init__(self, p: float = 0.1) -> None:
        super().__init__()
        if not 0 <= p < 1:
            raise ValueError(f"dropout probability must be in [0, 1), got {p}")
        self.p = p
        self.threshold = round(p * 65536) - 32768

    def forward(self, x: Tensor) -> Tensor:
        if not self.training or self.p == 0:
            return x
        words = torch.empty((x.numel() + 3) // 4, dtype=torch.int64, device=x.device)
        bits = words.random_(-(2**63), 2**63 - 1).view(torch.int16)[: x.numel()]
        keep = (bits >= self.threshold).view(x.shape)
        return torch.where(keep, x * (1.0 / (1.0 - self.p)), 0.0)
