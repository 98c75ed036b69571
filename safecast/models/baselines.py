"""Constant-velocity (CV) reference (docs/design.md, "The SUMO default" and "Evaluation protocol").

The target (agent 0) is extrapolated from its last observed position ``hist[:, -1, 0, :2]``
(the origin of the target frame) with its last observed velocity. The velocity is the finite
difference of the last two history positions, ``(p[-1] - p[-2]) / dt``, when both are observed
(``hist_mask``); otherwise it falls back to the recorded ``vx, vy`` at the last step. The target
is assumed observed at the last step, as the batch contract guarantees. ``dt`` is the model's
step (0.2 s at 5 Hz, 0.5 s for ApolloScape at 2 Hz), shared by history and future.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor, nn

from safecast.core.forecast import Forecast


def constant_velocity(batch: Mapping[str, Tensor], t_f: int, dt: float) -> Tensor:
    """Constant-velocity forecast of the target, ``[B, t_f, 2]`` (x, y in the target frame)."""
    hist, hist_mask = batch["hist"], batch["hist_mask"]
    if hist.ndim != 4 or hist.shape[-1] < 4:
        raise ValueError(f"hist must be [B, T_h, N, F>=4], got {tuple(hist.shape)}")
    if hist_mask.shape != hist.shape[:3]:
        raise ValueError(
            f"hist_mask must be [B, T_h, N] = {tuple(hist.shape[:3])}, got {tuple(hist_mask.shape)}"
        )
    if t_f < 1 or dt <= 0:
        raise ValueError(f"need t_f >= 1 and dt > 0, got t_f={t_f}, dt={dt}")
    last = hist[:, -1, 0, :2]
    velocity = hist[:, -1, 0, 2:4]
    if hist.shape[1] >= 2:
        both = (hist_mask[:, -1, 0] & hist_mask[:, -2, 0])[:, None]
        velocity = torch.where(both, (last - hist[:, -2, 0, :2]) / dt, velocity)
    times = dt * torch.arange(1, t_f + 1, dtype=hist.dtype, device=hist.device)
    return last[:, None, :] + times[None, :, None] * velocity[:, None, :]


def mean_velocity(batch: Mapping[str, Tensor], t_f: int, dt: float) -> Tensor:
    """Constant-velocity forecast from the target's *mean* observed velocity, ``[B, t_f, 2]``:
    the displacement from its first to its last observed history point over the time between
    them (the recorded velocity when only the last point is observed). Averaging over the
    history smooths the frame-timing jitter of low-rate data such as ApolloScape's 2 Hz."""
    hist, hist_mask = batch["hist"], batch["hist_mask"]
    steps = torch.arange(hist.shape[1], device=hist.device)
    observed = hist_mask[:, :, 0]
    first = torch.where(observed, steps, hist.shape[1]).amin(1)
    last = hist[:, -1, 0, :2]
    start = hist[
        torch.arange(hist.shape[0], device=hist.device), first.clamp(max=hist.shape[1] - 1), 0, :2
    ]
    span = (hist.shape[1] - 1 - first).to(hist.dtype) * dt
    velocity = torch.where(
        (span > 0)[:, None], (last - start) / span.clamp(min=dt)[:, None], hist[:, -1, 0, 2:4]
    )
    times = dt * torch.arange(1, t_f + 1, dtype=hist.dtype, device=hist.device)
    return last[:, None, :] + times[None, :, None] * velocity[:, None, :]


class ConstantVelocity(nn.Module):
    """CV baseline with the model's output layout, so the same evaluation code runs it.

    ``forward(batch)`` returns a :class:`Forecast` of one mode, ``traj [B, 1, T_f, 5]``, channels
    (mu_x, mu_y, sigma_x, sigma_y, rho) = (CV means, 1, 1, 0). It has no parameters.
    ``velocity``: ``"last"`` (the last two points, :func:`constant_velocity`) or ``"mean"``
    (:func:`mean_velocity`).
    """

    def __init__(self, dt: float, t_f: int, velocity: str = "last") -> None:
        super().__init__()
        if velocity not in ("last", "mean"):
            raise ValueError(f"velocity must be 'last' or 'mean', got {velocity!r}")
        self.dt = dt
        self.t_f = t_f
        self.extrapolate = constant_velocity if velocity == "last" else mean_velocity

    def forward(self, batch: Mapping[str, Tensor]) -> Forecast:
        """Unimodal CV forecast with unit sigma and zero correlation."""
        mean = self.extrapolate(batch, self.t_f, self.dt)
        ones = torch.ones_like(mean)
        rho = torch.zeros_like(mean[..., :1])
        return Forecast(torch.cat([mean, ones, rho], dim=-1)[:, None])
