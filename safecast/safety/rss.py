"""RSS safe distances (paper Eq. rss1, Eq. rss2) and the Dynamic Safety Graph node features.

The two distance functions accept torch tensors, numpy arrays or floats (broadcasting);
``rss_node_features`` is torch only and vectorised over ``[B, T, N, N]`` agent pairs.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
import torch
from torch import Tensor

from safecast.core.blocking import in_batch_blocks
from safecast.safety.params import RSSParams

ArrayT = TypeVar("ArrayT", Tensor, np.ndarray, float)

LANE_WIDTH = 3.7
"""Default lane width (m) for the lane relation when lane ids are unknown."""


def _pos(x: ArrayT) -> ArrayT:
    """``[x]_+``."""
    if isinstance(x, Tensor):
        return x.clamp(min=0.0)
    return np.maximum(x, 0.0)


def rss_longitudinal(v_rear: ArrayT, v_front: ArrayT, p: RSSParams) -> ArrayT:
    """Eq. rss1: minimum safe gap (m) between a rear and a front vehicle in the same lane.

    ``v_rear``/``v_front`` are longitudinal speeds (m/s). RSS assumes both drive in the same
    direction, so negative values are treated as standing still (clamped at 0). The result is
    non-decreasing in ``v_rear`` and non-increasing in ``v_front``. The rear and front terms are
    computed before they broadcast, so pairwise calls (``v[..., :, None]``, ``v[..., None, :]``)
    cost one pairwise subtraction.
    """
    return _pos(_rear_term(v_rear, p) - _front_term(v_front, p))


def _lateral_travel(v_toward: ArrayT, p: RSSParams) -> ArrayT:
    """Worst-case lateral travel toward the other vehicle: accelerate at ``alpha_max_lat`` for
    ``rho``, then brake at ``beta_min_lat`` to zero lateral speed."""
    v_rho = v_toward + p.rho * p.alpha_max_lat
    return 0.5 * (v_toward + v_rho) * p.rho + v_rho * abs(v_rho) / (2.0 * p.beta_min_lat)


def rss_lateral(v_left: ArrayT, v_right: ArrayT, p: RSSParams) -> ArrayT:
    """Eq. rss2: minimum safe lateral distance (m) between a left and a right vehicle.

    Velocities are lateral (m/s) along an axis pointing from the left to the right vehicle
    (our target frame's ``x``). In RSS notation ``v1 = v_left`` and ``v2 = v_right``, with
    ``v1,ρ = v1 + ρ α`` and ``v2,ρ = v2 - ρ α`` (each vehicle drifts toward the other during the
    response time; the paper prints ``+`` for both, which would let the right vehicle drift away
    in the worst case). The braking distance is written ``v|v| / 2β`` instead of the paper's
    ``±v² / 2β``: identical while both vehicles move toward each other (the case RSS derives),
    and it keeps the right sign when a vehicle moves away, so the distance is monotone in the
    approach speeds. ``μ`` is added outside the clamp, so the result is at least ``μ``.
    """
    return p.mu + _pos(_lateral_travel(v_left, p) + _lateral_travel(-v_right, p))


NO_PAIR = 1e9
"""Sentinel distance (m) standing in for "no such neighbour" inside the reductions."""


def _rear_term(v_rear: ArrayT, p: RSSParams) -> ArrayT:
    """Eq. rss1's rear-vehicle part: response-time travel plus braking distance at ``b_min``."""
    v_r = _pos(v_rear)
    return v_r * p.rho + 0.5 * p.a_max * p.rho**2 + (v_r + p.rho * p.a_max) ** 2 / (2.0 * p.b_min)


def _front_term(v_front: ArrayT, p: RSSParams) -> ArrayT:
    """Eq. rss1's front-vehicle part: its braking distance at ``b_max``."""
    return _pos(v_front) ** 2 / (2.0 * p.b_max)


def lane_relations(
    x: Tensor, lane: Tensor, lane_width: float = LANE_WIDTH
) -> tuple[Tensor, Tensor]:
    """Same-lane and adjacent-lane relations ``[..., N, N]`` (bool) of agent pairs.

    From lane ids where both are known (``>= 0``): same if equal, adjacent if they differ by 1.
    Otherwise from the lateral offset: same if ``|Δx| < w/2``, adjacent if
    ``w/2 <= |Δx| < 1.5 w``. Both cases are one "gap in lanes" compared with 0.5 and 1.5.
    """
    gap = _lane_gap(x, lane, torch.ones_like(lane, dtype=torch.bool), lane_width)
    same = gap < 0.5
    return same, ~same & (gap < 1.5)


def _lane_gap(x: Tensor, lane: Tensor, mask: Tensor, lane_width: float) -> Tensor:
    """``lane_relations``' gap in lanes ``[..., N, N]``, NaN or infinite for every pair with a
    masked agent (so no comparison relates it to anybody).

    Masked agents stand at an infinite offset: ``inf - inf`` is NaN and ``|finite - inf|`` is
    infinite, both false under ``<``. Where every valid agent's lane is known, or none is, the
    gap is one pairwise difference; only a mix takes the pairwise choice between the two (as
    does a graph being exported, whose control flow may not depend on the data)."""
    known = (lane >= 0) & mask
    offsets = torch.where(mask, x / lane_width, torch.inf)
    if not torch.compiler.is_exporting():
        if not known.any():
            return _pairwise_distance(offsets)
        if torch.equal(known, mask):
            return _pairwise_distance(torch.where(mask, lane.to(x.dtype), torch.inf))
    return torch.where(
        known[..., :, None] & known[..., None, :],
        _pairwise_distance(lane.to(x.dtype)),
        _pairwise_distance(offsets),
    )


def _pairwise_distance(values: Tensor) -> Tensor:
    """``|v_i − v_j|`` ``[..., N, N]`` of per-agent values ``[..., N]``."""
    return (values[..., :, None] - values[..., None, :]).abs_()


def _without_self(related: Tensor) -> Tensor:
    """``related [..., N, N]`` with its diagonal (every agent's relation to itself) cleared: a
    write of the ``N`` diagonal entries in place, or a mask while exporting (no in-place
    writes into views there)."""
    if torch.compiler.is_exporting():
        n = related.shape[-1]
        return related & ~torch.eye(n, dtype=torch.bool, device=related.device)
    related.diagonal(dim1=-2, dim2=-1).fill_(False)
    return related


def _largest_around(
    coord: Tensor, related: Tensor, ahead_values: Tensor, behind_values: Tensor
) -> tuple[Tensor, Tensor]:
    """For every agent ``i``: ``max_j ahead_values_j`` over the related ``j`` ahead of it
    (``coord_j >= coord_i``) and ``max_j behind_values_j`` over those behind it
    (``coord_j <= coord_i``); ``-NO_PAIR`` where there is none. ``related [..., N, N]`` must be
    symmetric and exclude ``i = j``: then ``j`` is behind ``i`` exactly where ``i`` is ahead of
    ``j``, so one pairwise mask serves both maxima (the second reduces its columns)."""
    ahead = (coord[..., None, :] >= coord[..., :, None]).logical_and_(related)
    front = torch.where(ahead, ahead_values[..., None, :], -NO_PAIR).amax(-1)
    rear = torch.where(ahead, behind_values[..., :, None], -NO_PAIR).amax(-2)
    return front, rear


def rss_node_features(
    hist: Tensor,
    mask: Tensor,
    lane: Tensor,
    p: RSSParams,
    lane_width: float = LANE_WIDTH,
) -> Tensor:
    """DSG node features ``[d_lon_max, d_lat_max]`` of ``_rss_node_features``, computed in
    cache-sized slices of the batch (``safecast.core.blocking``)."""
    t, n = hist.shape[1], hist.shape[2]
    return in_batch_blocks(
        lambda h, m, ln: _rss_node_features(h, m, ln, p, lane_width),
        hist,
        mask,
        lane,
        pairs_per_sample=t * n * n,
    )


def _rss_node_features(
    hist: Tensor, mask: Tensor, lane: Tensor, p: RSSParams, lane_width: float
) -> Tensor:
    """DSG node features ``[d_lon_max, d_lat_max]`` per agent and step, ``[B, T, N, 2]`` (m).

    ``d_lon_max``: the largest Eq. rss1 distance over the agent's valid same-lane neighbours, the
    rear vehicle (smaller ``y``) taking the role of ``v_r``. ``d_lat_max``: the largest Eq. rss2
    distance over its valid adjacent-lane neighbours, left/right by ``x`` order. 0 where there is
    no such neighbour and for masked agents; masked agents are nobody's neighbour.

    ``hist`` is ``[B, T, N, >=4]`` with ``x, y, vx, vy`` first; ``mask`` ``[B, T, N]`` bool;
    ``lane`` ``[B, T, N]`` int (``-1`` unknown).

    Both pair distances split into a term of each vehicle (``_rear_term`` − ``_front_term``;
    ``_lateral_travel`` of each toward the other), so the largest over the neighbours is a
    masked maximum of per-agent terms: ``max_j [R_i − F_j]_+ = [R_i − min_j F_j]_+``. That is
    the pairwise maximum of Eqs. rss1/rss2 with four ``[B, T, N, N]`` reductions instead of
    every pair's distance evaluated twice.
    """
    x, y, vx, vy = hist[..., 0], hist[..., 1], hist[..., 2], hist[..., 3]
    gap = _lane_gap(x, lane, mask, lane_width)
    same = gap < 0.5
    adjacent = (gap < 1.5).logical_xor_(same)
    same = _without_self(same)
    rear, front = _rear_term(vy, p), _front_term(vy, p)
    minus_min_front, max_rear = _largest_around(y, same, -front, rear)
    lon = torch.maximum(_pos(rear + minus_min_front), _pos(max_rear - front))
    toward_right, toward_left = _lateral_travel(vx, p), _lateral_travel(-vx, p)
    right, left = _largest_around(x, adjacent, toward_left, toward_right)
    best = torch.maximum(toward_right + right, left + toward_left)
    lat = torch.where(best > -NO_PAIR / 2, p.mu + _pos(best), 0.0)
    return torch.stack((lon, lat), -1) * mask[..., None]
