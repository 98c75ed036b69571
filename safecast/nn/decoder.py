"""Multimodal maneuver decoder (paper Eqs. M, P(Y|X), ε = f_dec, Eq. decoder).

It returns a :class:`~safecast.core.forecast.Forecast`: ``traj [B, M, T_f, 5]`` =
``(μx, μy, σx, σy, ρ)`` in metres, target frame; mode ``m = lat * 3 + lon``
(``LatManeuver``/``LonManeuver`` order), ``M = 9``, or ``M = 1`` without the maneuver heads
(ablation D: no logits).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from safecast.core.contract import LatManeuver, LonManeuver
from safecast.core.forecast import Forecast
from safecast.nn.temporal import mlp

N_LAT = len(LatManeuver)
N_LON = len(LonManeuver)
N_MODES = N_LAT * N_LON
LOG_SIGMA_RANGE = (-5.0, 6.0)
"""Bounds of ``log σ`` (σ from 6.7 mm to 403 m): keeps the NLL finite in float32."""
RHO_MAX = 0.999
"""``ρ = RHO_MAX · tanh(·)`` so that ``1 − ρ²`` stays positive in float32."""


def mode_conditions() -> tuple[Tensor, Tensor]:
    """One-hot (lat, lon) pairs of the modes, each ``[9, 3]``, row ``m = lat * 3 + lon``."""
    return (
        torch.eye(N_LAT).repeat_interleave(N_LON, 0),
        torch.eye(N_LON).repeat(N_LAT, 1),
    )


def repeated_input_lstm(lstm: nn.LSTM, x: Tensor, steps: int) -> Tensor:
    """``lstm(x[:, None].expand(-1, steps, -1))[0]``, ``[B, steps, H]``, for an input ``x [B, F]``
    that is the same at every step (``f_dec``'s), with ``lstm``'s own parameters.

    Written out for CPU speed (``python -m benchmarks.bench_decoder`` times SafeCast's forward
    with it against the ``nn.LSTM`` call); the same function within float32 rounding
    (``tests/test_nn.py``):

    - ``nn.LSTM`` projects the input anew at every step; here ``W_ih x + b`` is computed once,
      which halves the recurrence's multiply-adds.
    - No ``tanh``: ATen's vectorised ``tanh`` costs about 4x its sigmoid per element.
      ``tanh(z) = 2 σ(2z) − 1``, so the four gates take one sigmoid with the cell-gate rows of
      the weights doubled; the cell state is carried doubled, ``c2 = 2c = f c2 + i (4 σ_g − 2)``,
      so that ``tanh(c) = 2 σ(c2) − 1``; and the hidden state is carried negated,
      ``−h = o − 2 o σ(c2)`` (one ``addcmul``), with the recurrent weights negated to match.
    - The steps are stacked time-major (a plain copy) and negated back once.
    """
    hidden = lstm.hidden_size
    scale = torch.ones(4 * hidden, dtype=x.dtype, device=x.device)
    scale[2 * hidden : 3 * hidden] = 2.0
    inputs = F.linear(x, lstm.weight_ih_l0, lstm.bias_ih_l0 + lstm.bias_hh_l0) * scale
    recurrent = (lstm.weight_hh_l0 * -scale[:, None]).t()
    minus_h = c2 = None
    outputs = []
    for _ in range(steps):
        gates = inputs if minus_h is None else torch.addmm(inputs, minus_h, recurrent)
        i, f, g, o = gates.sigmoid().chunk(4, 1)
        c2 = (i * -2 if c2 is None else (f * c2).sub_(i, alpha=2)).addcmul_(i, g, value=4)
        minus_h = torch.addcmul(o, o, c2.sigmoid(), value=-2)
        outputs.append(minus_h)
    return torch.stack(outputs).neg_().transpose(0, 1)


class ManeuverDecoder(nn.Module):
    """Lateral/longitudinal softmax classifiers on ``F`` and ``f_dec = MLP(LSTM(MLP(·)))``.

    Every mode is decoded in one batched pass (``B·9`` rows). Row ``(b, m)`` of ``f_dec``'s input
    is ``F_b ‖ onehot(lat_m) ‖ onehot(lon_m) ‖ P(M_lat)_b ‖ P(M_lon)_b`` (``C + 12`` values): the
    paper's ``ε = f_dec(F ‖ P(M_lat) ‖ P(M_lon))`` plus the one-hot maneuver that names the mode
    (as in CS-LSTM). The probabilities are detached, so the maneuver heads are trained by the
    cross-entropy alone and stay calibrated as mixture weights. Under ablation D the input is
    ``F`` alone and one mode is decoded. Given ``modes [B]`` (training on the ground-truth
    maneuvers, whose loss reads that mode only), only row ``(b, modes[b])`` is decoded: the same
    values as the full pass's, for a ninth of its cost; ``traj`` is then ``[B, 1, T_f, 5]``.

    ``MLP(·)`` (Linear → ELU → Linear) gives one vector that is fed to the LSTM at each of the
    ``T_f`` steps; the output "MLP" is one linear layer (as CS-LSTM's output layer: a hidden layer
    there would run on all ``B·9·T_f`` rows) giving per step ``(d̃x, d̃y, log σx, log σy, ρ̃)``.
    Means are cumulative per-step displacements, ``μ_t = disp_scale · Σ_{s<=t} d̃_s``
    (a reparameterisation, not in the paper): ``disp_scale`` (m, about one step's travel at
    highway speed) keeps the LSTM in its unsaturated range — predicting O(100 m) positions
    directly, the decoder LSTM saturates early in training and the forecasts collapse to the
    batch mean. ``σ = exp(clamp(log σ))``, ``ρ = RHO_MAX · tanh(ρ̃)``.
    """

    def __init__(
        self,
        dim: int,
        t_f: int,
        lstm_hidden: int = 64,
        mlp_hidden: int = 192,
        multimodal: bool = True,
        disp_scale: float = 4.0,
    ) -> None:
        super().__init__()
        self.t_f = t_f
        self.disp_scale = disp_scale
        self.multimodal = multimodal
        if multimodal:
            self.lat_head = nn.Linear(dim, N_LAT)
            self.lon_head = nn.Linear(dim, N_LON)
            lat_oh, lon_oh = mode_conditions()
            self.register_buffer("modes", torch.cat((lat_oh, lon_oh), 1), persistent=False)
        in_dim = dim + 2 * (N_LAT + N_LON) if multimodal else dim
        self.mlp_in = mlp(in_dim, mlp_hidden, lstm_hidden)
        self.lstm = nn.LSTM(lstm_hidden, lstm_hidden, batch_first=True)
        self.head = nn.Linear(lstm_hidden, 5)

    def forward(
        self,
        f: Tensor,
        anchor: Tensor | None = None,
        modes: Tensor | None = None,
    ) -> Forecast:
        """``f [B, C]`` → the forecast (``traj [B, M, T_f, 5]``, logits ``[B, 3]`` each).

        ``anchor [B, T_f, 2]``, when given, is added to every mode's means.
        """
        b = f.shape[0]
        lat_logits = lon_logits = None
        if self.multimodal:
            lat_logits, lon_logits = self.lat_head(f), self.lon_head(f)
            probs = torch.cat((lat_logits.softmax(-1), lon_logits.softmax(-1)), -1).detach()
            conditions = self.modes.to(f.dtype)
            if modes is None:
                rows = torch.cat(
                    (
                        f[:, None].expand(b, N_MODES, -1),
                        conditions.expand(b, -1, -1),
                        probs[:, None].expand(b, N_MODES, -1),
                    ),
                    -1,
                ).reshape(b * N_MODES, -1)
            else:
                rows = torch.cat((f, conditions[modes.long()], probs), -1)
        else:
            rows = f
        h = repeated_input_lstm(self.lstm, self.mlp_in(rows), self.t_f)
        raw = self.head(h)
        n_modes = h.shape[0] // b
        mu = (raw[..., :2] * self.disp_scale).cumsum(1)
        if anchor is not None:
            mu = mu + anchor.repeat_interleave(n_modes, 0)
        sigma = raw[..., 2:4].clamp(*LOG_SIGMA_RANGE).exp()
        rho = RHO_MAX * torch.tanh(raw[..., 4:5])
        traj = torch.cat((mu, sigma, rho), -1).reshape(b, -1, self.t_f, 5)
        return Forecast(traj, lat_logits, lon_logits)
