"""Recorded-like position jitter: per-vehicle correlated offsets added to SUMO's exact positions.

Real tracks wander about their lane centre and their positions carry the reconstruction's
noise; SUMO's do neither. A :class:`Jitter` is white noise shaped by an AR(1) filter (lag-one
correlation ``correlation`` at 10 Hz, stationary standard deviation ``std``) and integrated
``order`` times, each integral leaking with time constant ``decay_s`` so the offset stays
bounded: ``order=1`` makes ``std`` a speed (m/s, a wander), ``order=2`` an acceleration (m/s²).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from safecast.core.errors import require

FRAME_S = 0.1
BURN_IN = 100
"""Frames drawn before a track's first so its offsets start stationary."""


@dataclass(frozen=True)
class Jitter:
    """A correlated offset process (see the module docstring); SI units."""

    std: float
    correlation: float
    decay_s: float
    order: int = 1

    def __post_init__(self) -> None:
        require(self.std >= 0, "std", self.std, ">= 0")
        require(0 <= self.correlation < 1, "correlation", self.correlation, "in [0, 1)")
        require(self.decay_s > 0, "decay_s", self.decay_s, "> 0 s")
        require(self.order in (1, 2), "order", self.order, "1 (a speed) or 2 (an acceleration)")

    def offsets(self, frames: int, rng: np.random.Generator) -> np.ndarray:
        """One track's offsets (m) at ``frames`` consecutive 10 Hz frames."""
        rho = self.correlation
        x = lfilter([self.std * np.sqrt(1 - rho**2)], [1, -rho], rng.normal(size=frames + BURN_IN))
        leak = np.exp(-FRAME_S / self.decay_s)
        for _ in range(self.order):
            x = lfilter([FRAME_S], [1, -leak], x)
        return x[BURN_IN:]


def track_offsets(vehicle: np.ndarray, jitter: Jitter, rng: np.random.Generator) -> np.ndarray:
    """Offsets for rows sorted by vehicle then frame (one gap-free track per vehicle)."""
    out = np.empty(vehicle.size)
    starts = np.flatnonzero(np.r_[True, vehicle[1:] != vehicle[:-1]])
    for a, b in zip(starts, np.r_[starts[1:], vehicle.size], strict=True):
        out[a:b] = jitter.offsets(b - a, rng)
    return out
