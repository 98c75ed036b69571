"""CS-LSTM baseline: Deo & Trivedi, "Convolutional Social Pooling for Vehicle Trajectory
Prediction" (CVPR Workshops 2018), written from the paper for this framework's batch contract.

Per batch (paper Sec. 4 "Model"; sizes from its Sec. 4.4 "Implementation details"):

1. LSTM encoder (Sec. 4.1): each vehicle's track ``(x, y)`` relative to the target at ``t`` →
   ``Linear(2, 32)`` → LeakyReLU(0.1) → LSTM(64), one encoder shared by the target and its
   neighbours; the final hidden state encodes the vehicle.
2. Social tensor (Sec. 4.2): a 13 × 3 grid around the target (3 lanes: left, own, right ×
   13 cells of 15 ft along the road); a neighbour's encoding is placed in its cell, empty cells
   are 0 (``social_grid_cells``).
3. Convolutional social pooling (Sec. 4.2): Conv 3×3 (64) → LeakyReLU → Conv 3×1 (16) →
   LeakyReLU → max-pool 2×1 (padding 1 along the road) → 16 × 5 = 80 values.
4. Dynamics encoding: the target's encoding → ``Linear(64, 32)`` → LeakyReLU; the context is
   ``social (80) ‖ dynamics (32)``.
5. Maneuver based decoder (Sec. 4.3; Sec. 3, ``P(Y|X) = Σ_i P(Y|m_i, X) P(m_i|X)``): softmax
   heads on the context for 3 lateral (keep, left, right) × 2 longitudinal (normal, braking)
   maneuvers; for each of the 6 maneuvers the context ‖ one-hot(lat) ‖ one-hot(lon) is fed at
   every future step to an LSTM(128) whose ``Linear(128, 5)`` output gives the bivariate
   Gaussian ``(μx, μy, σx, σy, ρ)`` of that step (Sec. 3, "Problem formulation").

Output: a ``safecast.core.forecast.Forecast``, ``traj [B, 6, T_f, 5]`` with mode
``m = lat * 2 + lon``, ``lat_logits [B, 3]``, ``lon_logits [B, 2]``; the framework's 3-class
longitudinal labels meet these logits through ``forecast.lon_labels_for``. All 6 modes are
always decoded (the paper's training decodes only the true maneuver; selecting that mode in the
loss trains the same function, and labels never enter ``forward``).

Departures from the paper, documented where made: metres instead of feet; masked history steps
leave the encoder state unchanged (``CSLSTM.encode``); a neighbour is placed by lane ids when
both are known, else by its lateral offset; two neighbours in one cell keep the nearer one;
``σ`` is clamped as in SafeCast's decoder; ``cv_anchor`` (off by default) offsets the means
from the constant-velocity extrapolation.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import Tensor, nn

from safecast.core.contract import LatManeuver
from safecast.core.forecast import Forecast, lon_labels_for
from safecast.models.baselines import constant_velocity
from safecast.nn.decoder import LOG_SIGMA_RANGE, RHO_MAX
from safecast.safety.rss import LANE_WIDTH

FOOT = 0.3048
GRID_LANES = 3
"""Columns of the social grid: left, own and right lane (paper Sec. 4.2)."""
N_LAT = len(LatManeuver)
N_LON = 2
"""CS-LSTM's longitudinal classes: 0 normal driving, 1 braking (paper Sec. 3, maneuver
classes)."""
N_MODES = N_LAT * N_LON


@dataclass
class CSLSTMConfig:
    """Hyper-parameters of CS-LSTM (paper Sec. 4.4 "Implementation details" unless noted).

    ``t_f`` future steps and ``dt`` the model step in seconds (as ``SafeCastConfig``: the data's,
    linked by the command line).
    ``input_embedding`` (32), ``encoder_size`` (64), ``dyn_embedding`` (32), ``decoder_size``
    (128), ``soc_conv_depth`` (64, 3×3), ``conv_3x1_depth`` (16), ``leaky_slope`` (0.1).
    ``grid_cells_lon`` (13) cells of ``cell_length_m`` (15 ft) along the road per lane.
    ``lane_width`` (ours): places neighbours by lateral offset where a lane id is unknown.
    ``cv_anchor`` (ours, off: the paper's plain output): decoded means are offsets from the
    target's constant-velocity extrapolation (``safecast.models.baselines.constant_velocity``).
    """

    t_f: int = 25
    dt: float = 0.2
    input_embedding: int = 32
    encoder_size: int = 64
    dyn_embedding: int = 32
    decoder_size: int = 128
    soc_conv_depth: int = 64
    conv_3x1_depth: int = 16
    grid_cells_lon: int = 13
    cell_length_m: float = 15 * FOOT
    lane_width: float = LANE_WIDTH
    leaky_slope: float = 0.1
    cv_anchor: bool = False

    def __post_init__(self) -> None:
        if self.grid_cells_lon < 5:
            raise ValueError(f"grid_cells_lon must be >= 5 (two convolutions), got {self}")
        if self.t_f < 1 or self.dt <= 0 or self.cell_length_m <= 0 or self.lane_width <= 0:
            raise ValueError(f"need t_f >= 1 and positive dt, cell_length_m, lane_width: {self}")

    @property
    def soc_embedding(self) -> int:
        """Size of the pooled social tensor: ``conv_3x1_depth`` × rows after the two
        convolutions (``grid_cells_lon - 4``) and the padded 2×1 max-pool (16 × 5 = 80)."""
        return self.conv_3x1_depth * ((self.grid_cells_lon - 4) // 2 + 1)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CSLSTMConfig:
        return cls(**data)


def social_grid_cells(
    hist: Tensor,
    hist_mask: Tensor,
    lane: Tensor,
    grid_cells_lon: int = 13,
    cell_length_m: float = 15 * FOOT,
    lane_width: float = LANE_WIDTH,
) -> Tensor:
    """Cell of each agent in the target's social grid at the last history step, ``[B, N]``
    (``row * 3 + column``; -1 for the target, masked agents and agents outside the grid).

    Column (paper Sec. 4.2, one per lane: 0 left, 1 own, 2 right of travel):
    ``1 + lane_n − lane_target`` when both lane ids are known (ids increase to the right),
    else ``1 + round(x / lane_width)``. Row: ``floor((y + L · cell / 2) / cell)`` with
    ``L = grid_cells_lon``, so the target's own position is the middle row and row 0 the
    farthest behind. When several agents share a cell the one nearest to the target (Euclidean
    distance at the last step) keeps it, ties going to the lower agent index.
    """
    b, _, n = hist_mask.shape
    x, y = hist[:, -1, :, 0], hist[:, -1, :, 1]
    lane_now = lane[:, -1].long()
    known = (lane_now >= 0) & (lane_now[:, :1] >= 0)
    lateral = torch.round(x / lane_width).long()
    column = 1 + torch.where(known, lane_now - lane_now[:, :1], lateral)
    row = torch.floor((y + grid_cells_lon * cell_length_m / 2) / cell_length_m).long()
    agent = torch.arange(n, device=hist.device).expand(b, n)
    ok = (
        hist_mask[:, -1].bool()
        & (agent > 0)
        & (column >= 0)
        & (column < GRID_LANES)
        & (row >= 0)
        & (row < grid_cells_lon)
    )
    cell = torch.where(ok, row * GRID_LANES + column, 0)
    n_cells = grid_cells_lon * GRID_LANES
    flat = torch.arange(b, device=hist.device)[:, None] * n_cells + cell
    dist = torch.where(ok, x.square() + y.square(), torch.inf)  # squared: the same order
    nearest = dist.new_full((b * n_cells,), torch.inf).scatter_reduce(0, flat[ok], dist[ok], "amin")
    ok = ok & (dist == nearest[flat])
    first = agent.new_full((b * n_cells,), n).scatter_reduce(0, flat[ok], agent[ok], "amin")
    ok = ok & (agent == first[flat])
    return torch.where(ok, cell, -1)


class CSLSTM(nn.Module):
    """CS-LSTM; ``forward(batch)`` → a ``Forecast`` (``traj [B, 6, T_f, 5]``, ``lat_logits
    [B, 3]``, ``lon_logits [B, 2]``; module docstring). Reads ``hist[..., :2]``, ``hist_mask`` and
    ``lane``; ground-truth maneuvers are never read from the batch. Training passes them as
    ``maneuvers = (lat, lon)`` (the framework's 3-class ``lon``) to decode only their mode, the
    one the loss reads (``traj [B, 1, T_f, 5]``). Any ``B``, ``N >= 1`` and ``T_h``."""

    def __init__(self, config: CSLSTMConfig) -> None:
        super().__init__()
        c = self.config = config
        context = c.soc_embedding + c.dyn_embedding
        self.input_embedding = nn.Linear(2, c.input_embedding)
        self.encoder = nn.LSTMCell(c.input_embedding, c.encoder_size)
        self.dynamics_embedding = nn.Linear(c.encoder_size, c.dyn_embedding)
        self.social_conv = nn.Conv2d(c.encoder_size, c.soc_conv_depth, 3)
        self.social_conv_3x1 = nn.Conv2d(c.soc_conv_depth, c.conv_3x1_depth, (3, 1))
        self.social_pool = nn.MaxPool2d((2, 1), padding=(1, 0))
        self.lat_head = nn.Linear(context, N_LAT)
        self.lon_head = nn.Linear(context, N_LON)
        self.decoder = nn.LSTM(context + N_LAT + N_LON, c.decoder_size, batch_first=True)
        self.output = nn.Linear(c.decoder_size, 5)
        self.act = nn.LeakyReLU(c.leaky_slope)
        modes = torch.cat(
            (torch.eye(N_LAT).repeat_interleave(N_LON, 0), torch.eye(N_LON).repeat(N_LAT, 1)), 1
        )
        self.register_buffer("modes", modes, persistent=False)

    def encode(self, xy: Tensor, mask: Tensor) -> Tensor:
        """Shared LSTM encoder (paper Sec. 4.1): ``xy [K, T, 2]``, ``mask [K, T]`` → final hidden
        state ``[K, encoder_size]``.

        Inputs at masked steps (the vehicle not observed then) are zeroed, and those steps leave
        ``(h, c)`` unchanged: the LSTM runs over the observed steps only, so a vehicle first
        seen at step ``k`` is encoded as a track of length ``T − k`` and no fake position
        enters the state. A vehicle never observed encodes to 0.
        """
        e = self.act(self.input_embedding(torch.where(mask[..., None], xy, 0.0)))
        h = e.new_zeros(xy.shape[0], self.config.encoder_size)
        c = torch.zeros_like(h)
        for t in range(xy.shape[1]):
            h_t, c_t = self.encoder(e[:, t], (h, c))
            step = mask[:, t, None]
            h, c = torch.where(step, h_t, h), torch.where(step, c_t, c)
        return h

    def forward(
        self, batch: dict[str, Tensor], maneuvers: tuple[Tensor, Tensor] | None = None
    ) -> Forecast:
        c = self.config
        dtype = self.output.weight.dtype
        hist, mask, lane = batch["hist"], batch["hist_mask"].bool(), batch["lane"]
        b = mask.shape[0]
        cells = social_grid_cells(hist, mask, lane, c.grid_cells_lon, c.cell_length_m, c.lane_width)
        bi, ni = (cells >= 0).nonzero(as_tuple=True)
        xy = hist[..., :2].to(dtype)
        tracks = torch.cat((xy[:, :, 0], xy[bi, :, ni]), 0)
        track_mask = torch.cat((mask[:, :, 0], mask[bi, :, ni]), 0)
        h = self.encode(tracks, track_mask)

        n_cells = c.grid_cells_lon * GRID_LANES
        grid = h.new_zeros(b * n_cells, c.encoder_size).index_put(
            (bi * n_cells + cells[bi, ni],), h[b:]
        )
        grid = grid.view(b, c.grid_cells_lon, GRID_LANES, -1).permute(0, 3, 1, 2)
        social = self.act(self.social_conv_3x1(self.act(self.social_conv(grid))))
        social = self.social_pool(social).flatten(1)
        context = torch.cat((social, self.act(self.dynamics_embedding(h[:b]))), 1)

        modes = self.modes.to(dtype)
        if maneuvers is None:
            rows = torch.cat(
                (context[:, None].expand(b, N_MODES, -1), modes.expand(b, -1, -1)), -1
            ).reshape(b * N_MODES, 1, -1)
        else:
            lat, lon = maneuvers[0].long(), lon_labels_for(maneuvers[1], N_LON)
            rows = torch.cat((context, modes[lat * N_LON + lon]), -1)[:, None]
        dec, _ = self.decoder(rows.expand(-1, c.t_f, -1))
        raw = self.output(dec).view(b, -1, c.t_f, 5)
        mu = raw[..., :2]
        if c.cv_anchor:
            mu = mu + constant_velocity(batch, c.t_f, c.dt).to(dtype)[:, None]
        sigma = raw[..., 2:4].clamp(*LOG_SIGMA_RANGE).exp()
        rho = RHO_MAX * torch.tanh(raw[..., 4:5])
        traj = torch.cat((mu, sigma, rho), -1)
        return Forecast(traj, self.lat_head(context), self.lon_head(context))
