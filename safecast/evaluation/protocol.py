"""How validation, test, ``predict``, the figures and the reports forecast and score: one
component (:class:`Evaluation`, the ``model.evaluation`` section) holding every choice that
changes the scored forecast but no weight."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import torch
from torch import Tensor, nn

from safecast.core.augment import mirror
from safecast.core.errors import ConfigError
from safecast.core.forecast import Forecast, PointForecast


@dataclass(frozen=True)
class Evaluation:
    """The evaluation protocol (docs/design.md, "Evaluation protocol").

    Args:
        horizons_s: horizons reported as RMSE (seconds ahead).
        per_type_metrics: also report ADE/FDE per agent type and WSADE/WSFDE (ApolloScape).
        point_forecast: the trajectory RMSE, ADE and FDE score and ``predict``'s challenge file
            submits: ``"mode"`` (the most probable mode, the paper's protocol) or
            ``"mixture_mean"`` (Σ_m P(m) μ_m).
        test_time_mirror: forecast the average (``Forecast.average``) of the network's forecast
            of the scene and of its mirror image (``augment.mirror``, mapped back), at twice the
            inference cost; False = the paper's single pass.
        ensemble_members: checkpoints of other runs of the same network (e.g. other seeds) whose
            forecasts are averaged with the module's own: an ensemble at ``len + 1`` times the
            inference cost. ``fit`` refuses it; ``export`` writes the module's own network only.
    """

    horizons_s: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0)
    per_type_metrics: bool = False
    point_forecast: PointForecast = "mode"
    test_time_mirror: bool = False
    ensemble_members: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.point_forecast not in ("mode", "mixture_mean"):
            raise ConfigError(
                f"model.evaluation.point_forecast = {self.point_forecast!r}: expected 'mode' or "
                "'mixture_mean'"
            )
        if not self.horizons_s or min(self.horizons_s) <= 0:
            raise ConfigError(
                f"model.evaluation.horizons_s = {list(self.horizons_s)}: expected one or more "
                "horizons > 0 s"
            )
        object.__setattr__(self, "horizons_s", tuple(float(h) for h in self.horizons_s))
        object.__setattr__(self, "ensemble_members", tuple(self.ensemble_members))

    @classmethod
    def of(cls, value: Evaluation | Mapping[str, Any] | None) -> Evaluation:
        """``value`` as an :class:`Evaluation` (saved hyper-parameters hold it as a mapping)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(value) - known)
        if unknown:
            raise ConfigError(f"model.evaluation: unknown {unknown}; expected keys {sorted(known)}")
        return cls(**value)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def evaluation_forecast(
    nets: Sequence[nn.Module], batch: dict[str, Tensor], test_time_mirror: bool
) -> Forecast:
    """The forecast validation and test score: the average of ``nets``' forecasts of the batch
    and, with ``test_time_mirror``, of its mirror image (mapped back); one net alone without
    mirroring is its own forecast."""
    forecasts = [net(batch) for net in nets]
    if test_time_mirror:
        flip = torch.ones(batch["hist"].shape[0], dtype=torch.bool, device=batch["hist"].device)
        flipped = mirror(batch, flip)
        forecasts += [net(flipped).mirrored() for net in nets]
    return forecasts[0] if len(forecasts) == 1 else Forecast.average(forecasts)
