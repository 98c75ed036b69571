"""The gap between two datasets' driving (``safecast data-stats --compare_config``): every
feature of :mod:`safecast.data.driving_features` over the same windows of both, and the
distance between the two distributions.

The windows are a DataModule's sample windows, every split's: the target's rows from its first
history point to its last future point. A per-row feature counts once per row that some window
covers, a per-window feature once per window, a lane change's duration once per lane change
inside a window. Distances, from ``scipy.stats``: the Wasserstein-1 distance (in the feature's
unit: how far the values must move, on average, to make one distribution the other) and the
two-sample Kolmogorov–Smirnov statistic (the largest gap between the two CDFs: 0 the same, 1
disjoint).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from safecast.core.errors import ConfigError
from safecast.data import driving_features as drive
from safecast.data.samples import SampleSet
from safecast.data.tracks import DenseTracks

if TYPE_CHECKING:
    from safecast.data.datamodule import TrajectoryDataModule

PERCENTILES = (5, 50, 95)
"""The percentiles of each distribution in the table."""


@dataclass(frozen=True)
class Windows:
    """One recording's sample windows: the first and last dense row of each (inclusive),
    whether a row lies in some window, and the model's step in frames."""

    first: np.ndarray
    last: np.ndarray
    covered: np.ndarray
    step: int


@dataclass(frozen=True)
class Feature:
    """A driving feature: its name, unit, what one value is of (a row, a window or a lane
    change) and how it is computed from a recording's tracks and windows."""

    name: str
    unit: str
    per: str
    values: Callable[[DenseTracks, Windows], np.ndarray]


def _rows(feature: Callable[[DenseTracks, int], np.ndarray]) -> Callable:
    """A per-row feature over the rows some window covers."""
    return lambda dense, w: feature(dense, w.step)[w.covered]


def _rates(dense: DenseTracks, w: Windows) -> np.ndarray:
    return drive.lane_change_rate(dense, w.first, w.last)


def _oscillations(dense: DenseTracks, w: Windows) -> np.ndarray:
    return drive.speed_oscillation(dense, w.step, w.first, w.last)


def _durations(dense: DenseTracks, w: Windows) -> np.ndarray:
    changes = drive.lane_changes(dense)
    return drive.lane_change_duration(dense, changes[w.covered[changes] & w.covered[changes + 1]])


FEATURES: tuple[Feature, ...] = (
    Feature("speed", "m/s", "row", _rows(drive.speed)),
    Feature("longitudinal acceleration", "m/s²", "row", _rows(drive.longitudinal_acceleration)),
    Feature("lateral acceleration", "m/s²", "row", _rows(drive.lateral_acceleration)),
    Feature("longitudinal jerk", "m/s³", "row", _rows(drive.jerk)),
    Feature("time headway", "s", "row", _rows(drive.time_headway)),
    Feature("gap to the leader", "m", "row", lambda d, w: drive.gap_to_leader(d)[w.covered]),
    Feature("lateral velocity", "m/s", "row", _rows(drive.lateral_velocity)),
    Feature("lane-change rate", "1/h", "window", _rates),
    Feature("lane-change duration", "s", "lane change", _durations),
    Feature("speed oscillation (std in a window)", "m/s", "window", _oscillations),
)
"""The features compared, in the table's order."""


def windows(sset: SampleSet) -> Windows:
    """The sample windows of ``sset`` (every sample, whatever its split)."""
    cfg, dense = sset.config, sset.dense
    first, _ = dense.rows(sset.target, sset.frame - cfg.step * (cfg.hist_len - 1))
    last, _ = dense.rows(sset.target, sset.frame + cfg.step * cfg.fut_len)
    edges = np.zeros(dense.valid.size + 1, np.int64)
    np.add.at(edges, first, 1)
    np.add.at(edges, last + 1, -1)
    covered = (np.cumsum(edges[:-1]) > 0) & dense.valid
    return Windows(first, last, covered, cfg.step)


def feature_values(sets: Sequence[SampleSet]) -> dict[str, np.ndarray]:
    """Every feature's finite values over the windows of ``sets``, pooled."""
    found: dict[str, list[np.ndarray]] = {f.name: [] for f in FEATURES}
    for sset in sets:
        window = windows(sset)
        for feature in FEATURES:
            values = feature.values(sset.dense, window)
            found[feature.name].append(values[np.isfinite(values)])
    return {name: np.concatenate(v) if v else np.zeros(0) for name, v in found.items()}


def window_counts(sets: Sequence[SampleSet]) -> dict[str, int]:
    """Recordings, target vehicles, windows and covered rows of ``sets``."""
    return {
        "recordings": len(sets),
        "vehicles": sum(int(np.unique(s.target).size) for s in sets),
        "windows": sum(len(s) for s in sets),
        "rows": sum(int(windows(s).covered.sum()) for s in sets),
    }


def window_shape(dm: TrajectoryDataModule) -> dict[str, float]:
    """What makes two DataModules' windows the same: points, step and raw rate."""
    w = dm.window
    return {"hist_len": w.hist_len, "fut_len": w.fut_len, "step": w.step, "rate_hz": dm.raw_rate_hz}


def check_same_windows(
    first: TrajectoryDataModule, second: TrajectoryDataModule, option: str
) -> None:
    """A :class:`ConfigError` naming ``option`` where the second DataModule's windows differ
    from the first's."""
    ours, theirs = window_shape(first), window_shape(second)
    if ours != theirs:
        text = ", ".join(f"{k} {theirs[k]:g} (the first data's: {v:g})" for k, v in ours.items()
                         if theirs[k] != v)  # fmt: skip
        raise ConfigError(f"{option}: its windows differ: {text}; compare the same windows")


def check_has_windows(dm: TrajectoryDataModule, name: str) -> None:
    """A :class:`ConfigError` naming ``name`` where the set-up DataModule has no window."""
    if not sum(len(s) for s in dm.sets):
        raise ConfigError(f"{name}: no sample windows to compare (safecast data-stats says why)")


def _summary(values: np.ndarray) -> dict[str, float]:
    if not values.size:
        return dict.fromkeys(["n", "mean", "std", *(f"p{p}" for p in PERCENTILES)], np.nan)
    percentiles = np.percentile(values, PERCENTILES)
    return {
        "n": values.size, "mean": float(values.mean()), "std": float(values.std()),
        **{f"p{p}": float(v) for p, v in zip(PERCENTILES, percentiles, strict=True)},
    }  # fmt: skip


def gap_frame(
    first: dict[str, np.ndarray], second: dict[str, np.ndarray], labels: Sequence[str]
) -> pd.DataFrame:
    """One row per feature (index ``feature``): its unit, what a value is of, each side's count,
    mean, std and percentiles (columns ``<label> <statistic>``), the Wasserstein distance and
    the KS statistic (NaN where a side has no value)."""
    from scipy import stats

    rows = []
    for feature in FEATURES:
        a, b = first[feature.name], second[feature.name]
        both = a.size and b.size
        rows.append({
            "feature": feature.name, "unit": feature.unit, "per": feature.per,
            **{f"{labels[0]} {k}": v for k, v in _summary(a).items()},
            **{f"{labels[1]} {k}": v for k, v in _summary(b).items()},
            "wasserstein": float(stats.wasserstein_distance(a, b)) if both else np.nan,
            "ks": float(stats.ks_2samp(a, b).statistic) if both else np.nan,
        })  # fmt: skip
    return pd.DataFrame(rows).set_index("feature")
