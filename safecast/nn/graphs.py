"""Per-step graph builders: Dynamic Intention Graph and Dynamic Safety Graph.

Both return dense boolean adjacencies ``[B, T, N, N]`` without self-loops (the
uncertainty-aware GAT adds them, ``nn.gat``); ``proximity_adjacency(..., self_loops=True)``,
which both are, gives every valid agent its self-loop directly (the graph whose
``attention_bias`` ``UncertaintyGAT.attend`` takes). Masked agents have no edges.
"""

from __future__ import annotations

import torch
from torch import Tensor

D_CLOSE = 25.0
"""DIG interaction radius (m). The paper (after GRIP) gives ``d_close = 25`` without a unit; our
data are SI, so we take 25 m."""

DSG_RADIUS = 25.0
"""DSG edge radius (m) between vehicle centres; see ``dsg_adjacency``."""


def proximity_adjacency(
    pos: Tensor, mask: Tensor, radius: float, self_loops: bool = False, rows: int | None = None
) -> Tensor:
    """``A[b, t, i, j] = valid_i ∧ valid_j ∧ i ≠ j ∧ ||p_i − p_j|| <= radius`` (without the
    ``i ≠ j`` for ``self_loops``), ``[B, T, N, N]``, or the first ``rows`` agents' rows
    ``[B, T, rows, N]``.

    ``pos`` ``[B, T, N, 2]`` (m), ``mask`` ``[B, T, N]`` bool. Masked agents stand at infinity,
    so every squared distance of theirs is infinite or NaN (``inf - inf``), both false under
    ``<=``: no mask is combined pair by pair, and a masked agent gets no self-loop.
    """
    far = torch.where(mask[..., None], pos, torch.inf)
    x, y = far[..., 0], far[..., 1]
    dist2 = (x[..., :rows, None] - x[..., None, :]).square_()
    dist2 += (y[..., :rows, None] - y[..., None, :]).square_()
    adj = dist2 <= radius**2
    if self_loops:
        return adj
    n = pos.shape[2]
    return adj & ~torch.eye(n, dtype=torch.bool, device=pos.device)[:rows]


def target_neighbourhood_first(pos: Tensor, mask: Tensor, radius: float) -> tuple[Tensor, Tensor]:
    """An agent order per sample ``[B, N]`` that puts first the agents the target (agent 0) is
    adjacent to at some step (``proximity_adjacency`` with self-loops: the target itself first,
    when it is valid at all), the others after them, each group in its original order; and the
    size of that neighbourhood per sample ``[B]``.

    Reordered so, every step's target neighbourhood lies among a sample's first ``size`` agents,
    which is what lets the GAT's first layer compute those rows only.
    """
    near = proximity_adjacency(pos, mask, radius, self_loops=True, rows=1)[:, :, 0].any(1)
    return torch.argsort((~near).to(torch.uint8), dim=-1, stable=True), near.sum(-1)


def dig_adjacency(pos: Tensor, mask: Tensor, d_close: float = D_CLOSE) -> Tensor:
    """DIG adjacency (paper Eq. for ``A^{t_k}``): agents within ``d_close`` of each other."""
    return proximity_adjacency(pos, mask, d_close)


def dsg_adjacency(pos: Tensor, mask: Tensor, radius: float = DSG_RADIUS) -> Tensor:
    """DSG adjacency: agents whose centres are within ``radius`` (Euclidean).

    The paper names the DSG threshold ``d_close^lon = 2.0 m``. As a Euclidean radius between
    vehicle centres that value would leave the DSG almost edgeless (cars are ~4.5 m long, so
    only overlapping vehicles would connect) and reduce the spatial encoder to a per-node MLP.
    We read the 2.0 m as the lateral offset under which two vehicles count as longitudinally
    related (≈ half a lane, which is what ``lane_width / 2`` = 1.85 m of ``safety.rss`` encodes;
    ``lane_width = 4.0`` reproduces it exactly), and give the DSG its own documented radius,
    by default the DIG's 25 m. The RSS information enters the DSG through its node features.
    """
    return proximity_adjacency(pos, mask, radius)
