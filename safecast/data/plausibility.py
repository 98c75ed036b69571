"""Plausibility summary of one file's sample sets, kept with its cache entry for ``data-stats``.

Speeds and accelerations are the dense features (backward differences, source values at a
track's first frames) over every observed row; a frame gap is a run of missing frames inside
one vehicle's track. A recording without samples gets the reason why.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from safecast.data.samples import SampleSet


def plausibility_summary(sets: Sequence[SampleSet]) -> dict[str, object]:
    """Rows, samples, speed/acceleration percentiles and frame gaps over ``sets``."""
    speed, accel, gaps = [], [], []
    for sset in sets:
        kin = sset.dense.kin[sset.dense.valid]
        speed.append(np.hypot(kin[:, 2], kin[:, 3]))
        accel.append(np.hypot(kin[:, 4], kin[:, 5]))
        gaps.append(frame_gaps(sset) / sset.dense.rate_hz)
    speed, accel, gaps = (np.concatenate(v) if v else np.zeros(0) for v in (speed, accel, gaps))
    return {
        "rows": int(speed.size),
        "samples": int(sum(len(s) for s in sets)),
        "speed_m_s": _quantiles(speed, {"p50": 50, "p99": 99, "max": 100}),
        "abs_accel_m_s2": _quantiles(accel, {"p99": 99, "max": 100}),
        "frame_gaps": int(gaps.size),
        "longest_gap_s": float(gaps.max(initial=0.0)),
        "no_samples": {s.dense.name: no_samples_reason(s) for s in sets if not len(s)},
    }


def _quantiles(values: np.ndarray, points: dict[str, float]) -> dict[str, float | None]:
    if not values.size:
        return dict.fromkeys(points)
    return {name: float(np.percentile(values, p)) for name, p in points.items()}


def frame_gaps(sset: SampleSet) -> np.ndarray:
    """Length (frames) of every run of missing frames inside a vehicle's track.

    Tracks start and end with an observed frame and lie back to back, so consecutive observed
    dense rows more than one apart always enclose a gap of one vehicle.
    """
    step = np.diff(np.nonzero(sset.dense.valid)[0]) - 1
    return step[step > 0]


def no_samples_reason(sset: SampleSet) -> str:
    """Why a recording has no sample: tracks too short, or no (vehicle, t) fully observed."""
    cfg, dense = sset.config, sset.dense
    history = cfg.step * (cfg.hist_len - 1) / dense.rate_hz
    future = cfg.step * cfg.fut_len / dense.rate_hz
    longest = float(dense.length.max(initial=0) - 1) / dense.rate_hz
    if longest < history + future:
        return (
            f"no vehicle is tracked for {history:g} s of history + {future:g} s of future "
            f"(the longest track spans {longest:.3g} s)"
        )
    return (
        "tracks are long enough, but no (vehicle, t) is observed at every point a sample needs "
        "(target type and frames, see the reader)"
    )
