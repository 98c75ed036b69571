"""RSS parameters and their data-driven estimation (paper, "Data-driven RSS Parameter Examination").

The paper fixes the reaction time and the lateral margin per environment and infers the
acceleration and braking limits from observed trajectories. ``RSSParams.highway`` and
``RSSParams.urban`` carry the fixed values; ``estimate_rss_params`` replaces the acceleration
limits with robust percentiles of a training split's accelerations.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, astuple, dataclass, fields, replace
from typing import Any

import numpy as np

from safecast.core.errors import ConfigError

log = logging.getLogger("safecast.safety")
G = 9.81
"""Standard gravity (m/s²): the ceiling of every estimated acceleration."""

FLOORS = {"a_max": 0.5, "b_min": 1.0, "b_max": 1.0, "alpha_max_lat": 0.1, "beta_min_lat": 0.1}
"""Sanity floors (m/s²) of the estimated limits: a too small braking limit makes the RSS
distances ``v² / 2b`` explode, so a noisy or idle training split must not push them to zero."""


@dataclass(frozen=True)
class RSSParams:
    """Parameters of Eq. rss1 and Eq. rss2 (SI units: s, m/s², m).

    ``rho`` reaction time; ``a_max`` maximum longitudinal acceleration of the rear vehicle during
    ``rho``; ``b_min`` minimum braking the rear vehicle applies afterwards; ``b_max`` maximum
    braking of the front vehicle; ``alpha_max_lat`` maximum lateral acceleration during ``rho``;
    ``beta_min_lat`` minimum lateral braking afterwards; ``mu`` lateral fluctuation margin.
    """

    rho: float = 0.8
    a_max: float = 3.5
    b_min: float = 4.0
    b_max: float = 8.0
    alpha_max_lat: float = 0.2
    beta_min_lat: float = 0.8
    mu: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            # Plain Python floats: a numpy scalar would compute in another precision inside
            # torch ops than the same value restored from a checkpoint (resume must be exact).
            value = float(getattr(self, f.name))
            object.__setattr__(self, f.name, value)
            if not np.isfinite(value) or value < 0 or (value == 0 and f.name != "mu"):
                raise ConfigError(
                    f"RSS parameter {f.name} = {value}: expected a finite "
                    f"{'non-negative' if f.name == 'mu' else 'positive'} number (the "
                    "model.rss settings, or the rss.values of a loaded checkpoint)"
                )

    @classmethod
    def highway(cls) -> RSSParams:
        """Highway defaults: ρ = 0.8 s and μ = 1.0 m (paper); accelerations are placeholders
        (ad-rss-lib defaults) until ``estimate_rss_params`` replaces them."""
        return cls(rho=0.8, mu=1.0)

    @classmethod
    def urban(cls) -> RSSParams:
        """Urban defaults: μ = 2.5 m.

        The paper says urban settings "adopt tighter constraints, including a reduced safety
        buffer of 2.5 m". 2.5 m is larger than the highway's 1.0 m, so "reduced" cannot refer to
        the highway value; we read "tighter constraints" as the operative phrase (a stricter, i.e.
        larger, required lateral margin among dense mixed traffic) and take μ = 2.5 m. The paper
        gives no urban reaction time, so ρ stays 0.8 s.
        """
        return cls(rho=0.8, mu=2.5)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    def to_tuple(self) -> tuple[float, ...]:
        """The values in field order (``from_tuple`` inverts it): a model buffer's layout."""
        return astuple(self)

    @classmethod
    def from_tuple(cls, values: tuple[float, ...] | list[float]) -> RSSParams:
        return cls(*values)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RSSParams:
        names = {f.name for f in fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown RSSParams fields: {sorted(unknown)}")
        return cls(**{k: float(v) for k, v in data.items()})


def _finite_1d(values: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64).ravel()
    if arr.size == 0:
        raise ValueError(f"{name} is empty: pass the observed accelerations of a training split")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains {np.sum(~np.isfinite(arr))} non-finite values")
    return arr


def _robust(values: np.ndarray, q: float, name: str, fallback: float) -> float:
    if values.size == 0:
        log.warning("no active samples to estimate RSS %s from; keeping %.3g", name, fallback)
        return fallback
    return float(np.clip(np.percentile(values, q), FLOORS[name], G))


def estimate_rss_params(
    lon_acc: np.ndarray,
    lat_acc: np.ndarray,
    base: RSSParams,
    percentile: float = 99.0,
    b_max_percentile: float = 99.9,
    b_min_percentile: float = 90.0,
    active: float = 0.1,
) -> RSSParams:
    """Infer the RSS acceleration limits from observed accelerations (m/s²) of a training split.

    Robust percentiles (``q`` given in percent):

    - ``a_max`` = p``percentile`` (99) of the positive longitudinal accelerations;
    - ``b_max`` = p``b_max_percentile`` (99.9) of the braking magnitudes ``-a`` (``a < 0``):
      the hardest braking a front vehicle is seen to do;
    - ``b_min`` = p``b_min_percentile`` (90) of the braking magnitudes: a firm braking that
      drivers routinely apply, the rear vehicle's guaranteed response (RSS's "b_min");
    - ``alpha_max_lat`` = p``percentile`` of ``|lateral acceleration|``;
    - ``beta_min_lat`` = p``b_min_percentile`` of ``|lateral acceleration|`` (lateral braking
      cannot be told apart from lateral acceleration without velocities, so both come from the
      magnitudes).

    Only *active* frames count: accelerations with ``|a| <= active`` (m/s², default 0.1) are
    steady driving, and letting them in would put the percentiles of a smooth recording (most
    frames at zero acceleration) on the sanity floors.

    Each value is clipped to ``[FLOORS[name], G]`` and ``b_max >= b_min`` is enforced; ``rho``
    and ``mu`` are kept from ``base``, and so is any limit with no active frame to estimate it
    from (logged). Raises ``ValueError`` on empty or non-finite input.
    """
    if not 0 < b_min_percentile <= b_max_percentile <= 100 or not 0 < percentile <= 100:
        raise ValueError("percentiles must satisfy 0 < q <= 100 and b_min_percentile <= b_max")
    lon = _finite_1d(lon_acc, "lon_acc")
    lat = np.abs(_finite_1d(lat_acc, "lat_acc"))
    lon, lat = lon[np.abs(lon) > active], lat[lat > active]
    braking = -lon[lon < 0]
    b_min = _robust(braking, b_min_percentile, "b_min", base.b_min)
    return replace(
        base,
        a_max=_robust(lon[lon > 0], percentile, "a_max", base.a_max),
        b_min=b_min,
        b_max=max(_robust(braking, b_max_percentile, "b_max", base.b_max), b_min),
        alpha_max_lat=_robust(lat, percentile, "alpha_max_lat", base.alpha_max_lat),
        beta_min_lat=_robust(lat, b_min_percentile, "beta_min_lat", base.beta_min_lat),
    )
