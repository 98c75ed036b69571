"""A network's forecast: a Gaussian mixture over maneuver modes (paper Eqs. M and P(Y|X)).

``traj [B, M, T_f, 5]`` holds per mode and step ``(μx, μy, σx, σy, ρ)`` in metres, target frame.
With maneuver heads, ``lat_logits [B, 3]`` and ``lon_logits [B, n_lon]`` give the mode
probabilities and mode ``m = lat * n_lon + lon`` (``LatManeuver``/``LonManeuver`` order):
``n_lon = 3`` for SafeCast (``M = 9``), 2 for CS-LSTM (normal / braking, ``M = 6``). Without
them (ablation D, constant velocity) there is one mode and no logits: one fact, ``multimodal``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor

from safecast.core.contract import LatManeuver, LonManeuver
from safecast.core.gaussian import bivariate_nll

PointForecast = Literal["mode", "mixture_mean"]
"""Which trajectory RMSE/ADE/FDE score and ``predict`` submits: the most probable mode's means
(the paper's protocol) or the mixture mean (docs/design.md, "Evaluation protocol")."""

N_LON = len(LonManeuver)


def lon_labels_for(lon: Tensor, n_lon: int) -> Tensor:
    """The framework's ``LonManeuver`` labels as labels of an ``n_lon``-class longitudinal head.

    ``n_lon = 3``: unchanged. ``n_lon = 2`` (CS-LSTM, "Maneuver classes": normal driving,
    braking): ``DECELERATE`` → 1 (braking), ``CONSTANT`` and ``ACCELERATE`` → 0 (normal).
    """
    if n_lon == N_LON:
        return lon.long()
    if n_lon == 2:
        return (lon.long() == LonManeuver.DECELERATE).long()
    raise ValueError(f"no longitudinal label map for {n_lon} classes (only 2 or {N_LON})")


@dataclass(frozen=True)
class Forecast:
    """The mixture a network outputs for a batch (module docstring for the layout)."""

    traj: Tensor
    lat_logits: Tensor | None = None
    lon_logits: Tensor | None = None

    def __post_init__(self) -> None:
        if (self.lat_logits is None) != (self.lon_logits is None):
            raise ValueError("Forecast: lat_logits and lon_logits come together or not at all")

    @property
    def multimodal(self) -> bool:
        """Whether the forecast has maneuver heads (and so mode probabilities)."""
        return self.lat_logits is not None

    @property
    def n_lon(self) -> int:
        """Number of longitudinal maneuver classes (1 without maneuver heads)."""
        return self.lon_logits.shape[-1] if self.lon_logits is not None else 1

    def mode_log_probs(self) -> Tensor:
        """``log P(lat) + log P(lon)`` per mode, ``[B, M]`` (zeros ``[B, 1]`` for one mode)."""
        if self.lat_logits is None or self.lon_logits is None:
            return self.traj.new_zeros(self.traj.shape[0], 1)
        lat = F.log_softmax(self.lat_logits, -1)
        lon = F.log_softmax(self.lon_logits, -1)
        return (lat[:, :, None] + lon[:, None, :]).flatten(1)

    def mode(self, index: Tensor) -> Tensor:
        """``traj[b, index[b]]`` → ``[B, T_f, 5]``."""
        gather = index.to(torch.long).view(-1, 1, 1, 1).expand(-1, 1, *self.traj.shape[2:])
        return self.traj.gather(1, gather).squeeze(1)

    def maneuver_mode(self, lat: Tensor, lon: Tensor) -> Tensor:
        """The mode of the maneuvers ``lat``/``lon [B]`` (framework labels), ``[B, T_f, 5]``;
        the only mode when there is one (ablation D, or a decoder that decoded only that mode)."""
        if not self.multimodal or self.traj.shape[1] == 1:
            return self.traj[:, 0]
        return self.mode(lat.long() * self.n_lon + lon_labels_for(lon, self.n_lon))

    def most_probable(self) -> Tensor:
        """The mode argmax lateral × argmax longitudinal (the single mode without maneuver
        heads), ``[B, T_f, 5]`` — the paper's point forecast."""
        if self.lat_logits is None or self.lon_logits is None:
            return self.traj[:, 0]
        return self.mode(self.lat_logits.argmax(-1) * self.n_lon + self.lon_logits.argmax(-1))

    def mixture_mean(self) -> Tensor:
        """``Σ_m P(m) μ_m``, ``[B, T_f, 2]`` (the single mode's mean without maneuver heads):
        the point forecast of least expected squared error under the model."""
        weights = self.mode_log_probs().exp().to(self.traj.dtype)
        return (weights[:, :, None, None] * self.traj[..., :2]).sum(1)

    def point(self, kind: PointForecast) -> Tensor:
        """The ``kind`` point forecast, ``[B, T_f, 2]``."""
        if kind == "mixture_mean":
            return self.mixture_mean()
        return self.most_probable()[..., :2]

    def nll(self, target: Tensor) -> Tensor:
        """Per-sample, per-step NLL of the whole mixture at ``target [B, T_f, 2]``, ``[B, T_f]``:
        ``−log Σ_m P(lat_m) P(lon_m) N(y_t; μ_mt, Σ_mt)`` (log-sum-exp over the modes; one
        Gaussian without maneuver heads). Mask the result with ``fut_mask``."""
        log_p = -bivariate_nll(self.traj, target[:, None])
        return -torch.logsumexp(self.mode_log_probs()[:, :, None] + log_p, 1)

    def mirrored(self) -> Forecast:
        """This forecast of a mirror-image scene (``augment.mirror``: ``x`` negated in the
        target frame) expressed in the scene's own frame: ``μx`` and ``ρ`` change sign, and the
        left and right lane-change modes (logits and trajectories) swap places."""
        traj = self.traj * self.traj.new_tensor([-1.0, 1.0, 1.0, 1.0, -1.0])
        if self.lat_logits is None or self.lon_logits is None:
            return Forecast(traj)
        swap = [int(LatManeuver.KEEP), int(LatManeuver.RIGHT), int(LatManeuver.LEFT)]
        b, modes = traj.shape[:2]
        if modes == len(swap) * self.n_lon:
            traj = traj.view(b, len(swap), self.n_lon, *traj.shape[2:])[:, swap].flatten(1, 2)
        return Forecast(traj, self.lat_logits[:, swap], self.lon_logits)

    @staticmethod
    def average(forecasts: Sequence[Forecast]) -> Forecast:
        """The equal-weight average of forecasts of the same batch with the same modes (a scene
        and its mirror image, the members of an ensemble): every mode's ``μ``, ``σ`` and ``ρ``
        averaged step by step, each maneuver head's probabilities averaged (its logits are
        their log)."""
        if not forecasts:
            raise ValueError("Forecast.average: no forecast to average")
        traj = torch.stack([f.traj for f in forecasts]).mean(0)
        if not all(f.multimodal for f in forecasts):
            return Forecast(traj)

        def mean_logits(logits: list[Tensor]) -> Tensor:
            log_p = torch.stack([F.log_softmax(x, -1) for x in logits])
            return torch.logsumexp(log_p, 0) - math.log(len(logits))

        return Forecast(
            traj,
            mean_logits([f.lat_logits for f in forecasts]),
            mean_logits([f.lon_logits for f in forecasts]),
        )

    def rows(self, index: slice | Tensor) -> Forecast:
        """The forecast of the batch rows ``index``."""
        lat, lon = self.lat_logits, self.lon_logits
        return Forecast(
            self.traj[index],
            None if lat is None else lat[index],
            None if lon is None else lon[index],
        )

    def tensors(self) -> dict[str, Tensor]:
        """The forecast's tensors by name (``traj`` and, with maneuver heads, the logits): the
        exported ONNX model's outputs and ``predict``'s arrays."""
        named = {"traj": self.traj, "lat_logits": self.lat_logits, "lon_logits": self.lon_logits}
        return {name: value for name, value in named.items() if value is not None}
