"""RSS violations of a forecast: how often the predicted target would stand in a dangerous
situation with another agent's *true* future position (paper Eqs. rss1, rss2).

As in RSS, a pair is in danger when it is closer than the safe distance *both* longitudinally
and laterally: per future step ``k`` and agent ``j`` (target frame at ``t``), ``|y_j − ŷ_k|`` is
below Eq. rss1 (the rear of the two by ``y`` takes ``v_r``) and ``|x_j − x̂_k|`` is below Eq.
rss2 (left/right by ``x``). Same-lane traffic is laterally unsafe by construction, so it reduces
to the longitudinal rule; a car two lanes over never is. Distances are centre to centre, as
Eqs. rss1/rss2 define them (box overlaps are ``safety.collisions``). Velocities are the finite
differences of the positions (the target starts at the origin at ``t``; agent ``j`` at its last
observed point).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor

from safecast.safety.params import RSSParams
from safecast.safety.rss import rss_lateral, rss_longitudinal


def _steps(
    positions: Tensor, start: Tensor, valid: Tensor, start_valid: Tensor, dt: float
) -> tuple[Tensor, Tensor]:
    """Velocities ``[B, T_f, ..., 2]`` of ``positions`` from ``start`` and where both ends are
    valid."""
    previous = torch.cat((start[:, None], positions[:, :-1]), 1)
    previous_valid = torch.cat((start_valid[:, None], valid[:, :-1]), 1)
    return (positions - previous) / dt, valid & previous_valid


def violated_steps(target: Tensor, batch: Mapping[str, Tensor], p: RSSParams, dt: float) -> Tensor:
    """``[B, T_f]`` bool: the steps at which ``target [B, T_f, 2]`` (a forecast or the truth) is
    in an RSS-dangerous situation with some other agent's true future position."""
    others, others_ok = batch["agents_fut"][:, :, 1:], batch["agents_fut_mask"][:, :, 1:]
    last, last_ok = batch["hist"][:, -1, 1:, :2], batch["hist_mask"][:, -1, 1:]
    other_v, other_ok = _steps(others, last, others_ok, last_ok, dt)
    origin = target.new_zeros(target.shape[0], 2)
    always = torch.ones_like(target[..., 0], dtype=torch.bool)
    target_v, _ = _steps(target, origin, always, always[:, 0], dt)
    dx = others[..., 0] - target[..., None, 0]
    dy = others[..., 1] - target[..., None, 1]
    tvx, tvy = target_v[..., None, 0], target_v[..., None, 1]
    ovx, ovy = other_v[..., 0], other_v[..., 1]
    lon_safe = torch.where(dy >= 0, rss_longitudinal(tvy, ovy, p), rss_longitudinal(ovy, tvy, p))
    lat_safe = torch.where(dx >= 0, rss_lateral(tvx, ovx, p), rss_lateral(ovx, tvx, p))
    dangerous = (dy.abs() < lon_safe) & (dx.abs() < lat_safe)
    return (dangerous & other_ok).any(-1)
