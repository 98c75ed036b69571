"""RSS violations of a forecast: how often the predicted target would stand closer to another
agent's *true* future position than the RSS safe distance (paper Eqs. rss1, rss2).

Per future step ``k`` and agent ``j`` (all in the target frame at ``t``): the lane relation comes
from the lateral offset ``|x_j − x̂_k|`` in lane widths (same below 0.5, adjacent from 0.5 to
1.5; future lane ids are not in the sample contract). Same lane: the rear of the two by ``y``
takes ``v_r`` of Eq. rss1, and the step is a violation if ``|y_j − ŷ_k|`` is below it.
Adjacent lanes: left/right by ``x``, Eq. rss2, violated if ``|x_j − x̂_k|`` is below it.
Distances are centre to centre (the contract has no vehicle lengths). Velocities are the
finite differences of the positions (the target starts at the origin at ``t``; agent ``j``
at its last observed point).
"""

from __future__ import annotations

import torch
from torch import Tensor

from safecast.safety.params import RSSParams
from safecast.safety.rss import LANE_WIDTH, rss_lateral, rss_longitudinal


def _steps(positions: Tensor, start: Tensor, valid: Tensor, start_valid: Tensor, dt: float):
    """Velocities ``[B, T_f, ..., 2]`` of ``positions`` from ``start`` and where both ends are
    valid."""
    previous = torch.cat((start[:, None], positions[:, :-1]), 1)
    previous_valid = torch.cat((start_valid[:, None], valid[:, :-1]), 1)
    return (positions - previous) / dt, valid & previous_valid


def violated_steps(
    target: Tensor,
    batch: dict[str, Tensor],
    p: RSSParams,
    dt: float,
    lane_width: float = LANE_WIDTH,
) -> Tensor:
    """``[B, T_f]`` bool: the steps at which ``target [B, T_f, 2]`` (a forecast or the truth) is
    closer to some other agent's true future position than the RSS safe distance."""
    others, others_ok = batch["agents_fut"][:, :, 1:], batch["agents_fut_mask"][:, :, 1:]
    last, last_ok = batch["hist"][:, -1, 1:, :2], batch["hist_mask"][:, -1, 1:]
    other_v, other_ok = _steps(others, last, others_ok, last_ok, dt)
    origin = target.new_zeros(target.shape[0], 2)
    always = torch.ones_like(target[..., 0], dtype=torch.bool)
    target_v, _ = _steps(target, origin, always, always[:, 0], dt)
    dx = others[..., 0] - target[..., None, 0]
    dy = others[..., 1] - target[..., None, 1]
    lanes = dx.abs() / lane_width
    tvx, tvy = target_v[..., None, 0], target_v[..., None, 1]
    ovx, ovy = other_v[..., 0], other_v[..., 1]
    behind = dy >= 0
    lon_safe = torch.where(behind, rss_longitudinal(tvy, ovy, p), rss_longitudinal(ovy, tvy, p))
    left = dx >= 0
    lat_safe = torch.where(left, rss_lateral(tvx, ovx, p), rss_lateral(ovx, tvx, p))
    same = (lanes < 0.5) & (dy.abs() < lon_safe)
    adjacent = (lanes >= 0.5) & (lanes < 1.5) & (dx.abs() < lat_safe)
    return ((same | adjacent) & other_ok).any(-1)
