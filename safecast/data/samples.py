"""Sample index: target times, neighbours, maneuver labels (CS-LSTM conventions).

A :class:`SampleSet` holds a recording's dense tracks plus, per sample, the target vehicle, the
frame ``t`` of its last observed point, its maneuver labels and its neighbour list (CSR, any
number of neighbours). Windows are built from frame numbers: history ``t - step*(T_h-1) .. t``,
future ``t + step .. t + step*T_f``.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from safecast.core.contract import LatManeuver, LonManeuver
from safecast.core.errors import require
from safecast.data.tracks import DenseTracks, TrackLimits, Tracks, densify

NGSIM_NEIGHBOUR_RANGE_M = 90 * 0.3048


@dataclass(frozen=True)
class WindowConfig:
    """Windowing, neighbour and labelling settings (defaults: NGSIM at 10 Hz → 5 Hz).

    ``step`` raw frames per model step; ``stride`` raw frames between sample times (samples are
    taken where ``frame % stride == 0``); lateral label window ``lat_window`` raw frames either
    side (4 s); longitudinal ratio over ``lon_past``/``lon_future`` raw frames (3 s / 5 s).
    ``max_track_s``/``max_gap_s`` bound the dense layout (:class:`TrackLimits`).
    """

    hist_len: int = 16
    fut_len: int = 25
    step: int = 2
    stride: int = 1
    neighbour_range_m: float = NGSIM_NEIGHBOUR_RANGE_M
    lat_window: int = 40
    lon_past: int = 30
    lon_future: int = 50
    accel_ratio: float = 1.25
    decel_ratio: float = 0.8
    max_track_s: float = TrackLimits.max_track_s
    max_gap_s: float = TrackLimits.max_gap_s

    def __post_init__(self) -> None:
        for name in ("hist_len", "fut_len", "step", "stride"):
            require(getattr(self, name) >= 1, f"window.{name}", getattr(self, name), ">= 1")
        for name in ("neighbour_range_m", "max_track_s", "max_gap_s"):
            require(getattr(self, name) > 0, f"window.{name}", getattr(self, name), "> 0")
        require(
            0 < self.decel_ratio < 1 < self.accel_ratio,
            "window.decel_ratio/accel_ratio", (self.decel_ratio, self.accel_ratio),
            "0 < decel_ratio < 1 < accel_ratio",
        )  # fmt: skip

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    @property
    def limits(self) -> TrackLimits:
        return TrackLimits(self.max_track_s, self.max_gap_s)


@dataclass
class SampleSet:
    """Samples of one recording over its dense tracks."""

    dense: DenseTracks
    config: WindowConfig
    target: np.ndarray  # [S] vehicle index into dense
    frame: np.ndarray  # [S] frame of t
    lat: np.ndarray  # [S] LatManeuver
    lon: np.ndarray  # [S] LonManeuver
    nbr_ptr: np.ndarray  # [S+1]
    nbr: np.ndarray  # [E] vehicle indices
    heading: np.ndarray | None = None  # [S] rotation into the target frame; None = road frame

    def __len__(self) -> int:
        return int(self.target.size)

    def neighbours(self, i: int) -> np.ndarray:
        return self.nbr[self.nbr_ptr[i] : self.nbr_ptr[i + 1]]


def build_samples(tracks: Tracks, config: WindowConfig) -> SampleSet:
    """Highway samples: lane-based neighbours and lane-change / speed-ratio maneuvers."""
    dense = densify(tracks, diff_frames=config.step, limits=config.limits)
    target, frame = candidate_times(dense, config)
    lat = lateral_from_lanes(dense, target, frame, config.lat_window)
    lon = longitudinal_from_speed(dense, target, frame, config)
    nbr_ptr, nbr = lane_neighbours(dense, target, frame, config.neighbour_range_m)
    return SampleSet(dense, config, target, frame, lat, lon, nbr_ptr, nbr)


def candidate_times(dense: DenseTracks, config: WindowConfig) -> tuple[np.ndarray, np.ndarray]:
    """(vehicle, t) pairs with full history and future span and the target present at t.

    Like CS-LSTM, a target must be observed at ``t``, at the first history point and at the
    last future point; frames missing in between are masked, not interpolated.
    """
    back = config.step * (config.hist_len - 1)
    ahead = config.step * config.fut_len
    lo = dense.first + back
    hi = dense.first + dense.length - 1 - ahead
    lo = lo + (-lo) % config.stride
    count = np.maximum((hi - lo) // config.stride + 1, 0)
    veh = np.repeat(np.arange(dense.first.size), count)
    ptr = np.concatenate(([0], np.cumsum(count)))
    frame = lo[veh] + config.stride * (np.arange(veh.size) - ptr[veh])
    ok = np.ones(veh.size, bool)
    for shift in (0, -back, ahead):
        ok &= dense.rows(veh, frame + shift)[1]
    return veh[ok], frame[ok]


def _filled_lane(dense: DenseTracks, veh: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Lane at a frame clipped into the track, taking the nearest earlier valid lane."""
    offset = np.clip(frame - dense.first[veh], 0, dense.length[veh] - 1)
    rows = dense.start[veh] + offset
    known = np.where(dense.valid & (dense.lane >= 0), np.arange(dense.valid.size), -1)
    last_known = np.maximum.accumulate(known)
    src = last_known[rows]
    ok = src >= dense.start[veh]
    return np.where(ok, dense.lane[np.maximum(src, 0)], -1).astype(np.int64)


def lateral_from_lanes(
    dense: DenseTracks, veh: np.ndarray, frame: np.ndarray, window: int
) -> np.ndarray:
    """CS-LSTM lateral label: lane at t+window (else t-window) differs from the lane at t.

    Lane ids increase to the right of travel, so a larger later lane is RIGHT. The future
    change, when there is one, decides; otherwise a change in the past window does.
    """
    now = _filled_lane(dense, veh, frame)
    ahead = _filled_lane(dense, veh, frame + window)
    before = _filled_lane(dense, veh, frame - window)
    lat = np.full(veh.size, int(LatManeuver.KEEP), np.int64)
    past = (now >= 0) & (before >= 0)
    lat[past & (now > before)] = LatManeuver.RIGHT
    lat[past & (now < before)] = LatManeuver.LEFT
    future = (now >= 0) & (ahead >= 0) & (ahead != now)
    lat[future & (ahead > now)] = LatManeuver.RIGHT
    lat[future & (ahead < now)] = LatManeuver.LEFT
    return lat


def longitudinal_from_speed(
    dense: DenseTracks, veh: np.ndarray, frame: np.ndarray, config: WindowConfig
) -> np.ndarray:
    """r = mean speed over t..t+5 s / mean over t-3 s..t; < 0.8 decelerate, > 1.25 accelerate.

    Mean speeds are displacements along travel over the window (clipped to the track, as
    CS-LSTM); a sample whose window end points are missing is labelled constant.
    """
    first = dense.first[veh]
    last = first + dense.length[veh] - 1
    lb = np.maximum(frame - config.lon_past, first)
    ub = np.minimum(frame + config.lon_future, last)
    y = dense.pos[:, 1]
    y_lb, y_t, y_ub = (y[dense.rows(veh, f)[0]] for f in (lb, frame, ub))
    with np.errstate(invalid="ignore", divide="ignore"):
        v_past = (y_t - y_lb) / (frame - lb)
        v_fut = (y_ub - y_t) / (ub - frame)
        ratio = v_fut / v_past
    lon = np.full(veh.size, int(LonManeuver.CONSTANT), np.int64)
    known = np.isfinite(ratio) & (v_past > 0)
    lon[known & (ratio < config.decel_ratio)] = LonManeuver.DECELERATE
    lon[known & (ratio > config.accel_ratio)] = LonManeuver.ACCELERATE
    return lon


def lane_neighbours(
    dense: DenseTracks, veh: np.ndarray, frame: np.ndarray, lon_range: float
) -> tuple[np.ndarray, np.ndarray]:
    """Vehicles in the target's and both adjacent lanes within ±lon_range at t (CS-LSTM grid).

    Vectorised: valid rows are grouped by (frame, lane); every row gets the sortable key
    ``group rank * span + y``, so each sample's neighbours in a lane are one contiguous
    ``searchsorted`` range. Ranks, not raw frame or lane numbers, keep the keys small and exact
    whatever the frame ids are.
    """
    rows = np.nonzero(dense.valid & (dense.lane >= 0))[0]
    if rows.size == 0:
        return np.zeros(veh.size + 1, np.int64), np.zeros(0, np.int32)
    row_veh = np.repeat(np.arange(dense.first.size), dense.length)[rows]
    row_frame = dense.first[row_veh] + rows - dense.start[row_veh]
    row_lane = dense.lane[rows].astype(np.int64)
    row_y = dense.pos[rows, 1]
    span = float(np.ptp(row_y)) + 4 * lon_range + 1.0
    y0 = row_y.min() - 2 * lon_range
    f0 = int(row_frame.min())
    lanes = int(row_lane.max()) + 3

    def pair(frames: np.ndarray, lane: np.ndarray) -> np.ndarray:
        return (frames - f0) * lanes + lane + 1

    groups, group = np.unique(pair(row_frame, row_lane), return_inverse=True)
    row_key = group * span + (row_y - y0)
    order = np.argsort(row_key, kind="stable")
    sorted_key = row_key[order]
    sorted_veh = row_veh[order]

    t_rows, _ = dense.rows(veh, frame)
    t_lane = dense.lane[t_rows].astype(np.int64)
    t_y = dense.pos[t_rows, 1]
    starts, stops = [], []
    for d_lane in (-1, 0, 1):
        lane = t_lane + d_lane
        wanted = pair(frame, lane)
        rank = np.minimum(np.searchsorted(groups, wanted), groups.size - 1)
        usable = (t_lane >= 0) & (lane >= 0) & (groups[rank] == wanted)
        lo = np.searchsorted(sorted_key, rank * span + (t_y - lon_range - y0), side="left")
        hi = np.searchsorted(sorted_key, rank * span + (t_y + lon_range - y0), side="right")
        starts.append(lo)
        stops.append(np.where(usable, hi, lo))
    return gather_ranges(np.stack(starts, 1), np.stack(stops, 1), sorted_veh, veh)


def gather_ranges(
    starts: np.ndarray, stops: np.ndarray, values: np.ndarray, exclude: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate ``values[start:stop]`` ranges per sample into CSR, dropping ``exclude``.

    Neighbours come ordered by lane offset (left, own, right), then longitudinally.
    """
    counts = stops - starts
    total = counts.sum(axis=1)
    flat_counts = counts.ravel()
    owner = np.repeat(np.arange(starts.shape[0]), total)
    flat_start = np.repeat(starts.ravel(), flat_counts)
    run_start = np.cumsum(flat_counts) - flat_counts
    within = np.arange(flat_counts.sum()) - np.repeat(run_start, flat_counts)
    picked = values[flat_start + within]
    keep = picked != exclude[owner]
    ptr = np.concatenate(([0], np.cumsum(np.bincount(owner[keep], minlength=starts.shape[0]))))
    return ptr.astype(np.int64), picked[keep].astype(np.int32)


def assign_split(
    vehicle_id: np.ndarray, seed: int, recording: str, fractions: tuple[float, float, float]
) -> np.ndarray:
    """Split label per vehicle (0 train, 1 val, 2 test), 70/10/20 by vehicle id (CS-LSTM).

    Deterministic in (seed, recording name, the set of ids); independent of row order.
    """
    ids = np.unique(vehicle_id)
    rng = np.random.default_rng([seed, zlib.crc32(recording.encode())])
    shuffled = ids[rng.permutation(ids.size)]
    bounds = np.round(np.cumsum(fractions)[:2] * ids.size).astype(int)
    label_sorted = np.zeros(ids.size, np.int8)
    label_sorted[bounds[0] : bounds[1]] = 1
    label_sorted[bounds[1] :] = 2
    labels = np.empty(ids.size, np.int8)
    labels[np.searchsorted(ids, shuffled)] = label_sorted
    return labels[np.searchsorted(ids, vehicle_id)]


def target_split(sset: SampleSet, seed: int, fractions: tuple[float, float, float]) -> np.ndarray:
    """Split label per sample (int8) from its target vehicle's :func:`assign_split` label."""
    per_vehicle = assign_split(sset.dense.vehicle_id, seed, sset.dense.name, fractions)
    return per_vehicle[sset.target].astype(np.int8)


def file_splits(names: Sequence[str], seed: int, fractions: tuple[float, float, float]) -> dict:
    """Split code (0 train, 1 val, 2 test) per file name: a seeded permutation of the sorted
    names, cut by ``fractions`` (e.g. 70/10/20 of the files)."""
    ordered = sorted(set(names))
    codes = assign_split(np.arange(len(ordered)), seed, "apolloscape-files", fractions)
    return dict(zip(ordered, codes.tolist(), strict=True))
