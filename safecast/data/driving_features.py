"""Driving features of one recording's tracks, one function each (``safecast data-stats
--compare_config`` compares their distributions between two datasets).

Every function reads a :class:`DenseTracks` — SI units, road frame (``x`` lateral, positive to
the right; ``y`` along travel; lane ids increase to the right), one dense row per vehicle and
frame at ``dense.rate_hz`` — and returns one value per dense row (NaN where the feature is
undefined), per window or per lane change. Derivatives are backward differences over ``step``
frames (the model's step, so they are what its inputs see), NaN where a frame they need is
missing or lies before the track's start. A window is a range of rows ``first..last``
(inclusive) of one vehicle's track.
"""

from __future__ import annotations

import numpy as np

from safecast.data.tracks import DenseTracks

MIN_HEADWAY_SPEED = 1.0
"""m/s: below it a vehicle has no time headway (the gap over a near-zero speed)."""
CHANGE_REACH_S = 4.0
"""s either side of a lane switch in which its lateral move is measured (CS-LSTM's 4 s)."""
MIN_SHIFT_M = 2.0
"""m: a lane change whose measured lateral shift is smaller (its track ends mid-move) has no
duration."""
WINDOW_CHUNK = 8192
"""Windows whose speeds are gathered at once (8192 windows of 81 rows: 5 MB)."""


def _vehicle(dense: DenseTracks) -> np.ndarray:
    """Each dense row's vehicle index."""
    return np.repeat(np.arange(dense.start.size), dense.length)


def _offset(dense: DenseTracks) -> np.ndarray:
    """Each dense row's frame offset inside its vehicle's track."""
    return np.arange(dense.valid.size) - dense.start[_vehicle(dense)]


def backward_difference(values: np.ndarray, dense: DenseTracks, step: int) -> np.ndarray:
    """``(values[r] - values[r - step]) / (step / rate)`` per row; NaN in a track's first
    ``step`` frames and where either value is NaN (a missing row)."""
    out = np.full(values.shape, np.nan)
    out[step:] = (values[step:] - values[:-step]) * (dense.rate_hz / step)
    out[_offset(dense) < step] = np.nan
    return out


def _position(dense: DenseTracks, axis: int) -> np.ndarray:
    """Lateral (0) or longitudinal (1) positions, NaN where a row is missing."""
    return np.where(dense.valid, dense.pos[:, axis], np.nan)


def lateral_velocity(dense: DenseTracks, step: int) -> np.ndarray:
    """Lateral velocity (m/s, positive to the right)."""
    return backward_difference(_position(dense, 0), dense, step)


def longitudinal_velocity(dense: DenseTracks, step: int) -> np.ndarray:
    """Velocity along travel (m/s)."""
    return backward_difference(_position(dense, 1), dense, step)


def speed(dense: DenseTracks, step: int) -> np.ndarray:
    """Speed (m/s): the norm of the velocity."""
    return np.hypot(lateral_velocity(dense, step), longitudinal_velocity(dense, step))


def longitudinal_acceleration(dense: DenseTracks, step: int) -> np.ndarray:
    """Acceleration along travel (m/s²)."""
    return backward_difference(longitudinal_velocity(dense, step), dense, step)


def lateral_acceleration(dense: DenseTracks, step: int) -> np.ndarray:
    """Lateral acceleration (m/s², positive to the right)."""
    return backward_difference(lateral_velocity(dense, step), dense, step)


def jerk(dense: DenseTracks, step: int) -> np.ndarray:
    """Longitudinal jerk (m/s³): the change of the acceleration along travel."""
    return backward_difference(longitudinal_acceleration(dense, step), dense, step)


def leader(dense: DenseTracks) -> np.ndarray:
    """Each row's leader: the dense row of the nearest vehicle ahead (larger ``y``) in the same
    lane at the same frame, -1 where there is none (or the lane is unknown, the row missing)."""
    frame = dense.first[_vehicle(dense)] + _offset(dense)
    rows = np.nonzero(dense.valid & (dense.lane >= 0))[0]
    rows = rows[np.lexsort((dense.pos[rows, 1], dense.lane[rows], frame[rows]))]
    same = (frame[rows[1:]] == frame[rows[:-1]]) & (dense.lane[rows[1:]] == dense.lane[rows[:-1]])
    out = np.full(dense.valid.size, -1, np.int64)
    out[rows[:-1][same]] = rows[1:][same]
    return out


def _fronts(dense: DenseTracks) -> tuple[np.ndarray, np.ndarray]:
    """Each row's front bumper along travel (m) and its vehicle's length (m; 0 unknown)."""
    size = dense.vehicle_size[_vehicle(dense)].astype(np.float64)
    return dense.pos[:, 1] - size[:, 2] + size[:, 0] / 2, size[:, 0]


def gap_to_leader(dense: DenseTracks) -> np.ndarray:
    """Bumper-to-bumper gap to the leader (m): its rear minus one's front; NaN without one."""
    lead = leader(dense)
    front, length = _fronts(dense)
    ahead = lead >= 0
    gap = np.full(lead.size, np.nan)
    gap[ahead] = front[lead[ahead]] - length[lead[ahead]] - front[ahead]
    return gap


def time_headway(dense: DenseTracks, step: int) -> np.ndarray:
    """Time headway (s) as NGSIM's ``Time_Headway``: the front-to-front distance to the leader
    over one's speed; NaN without a leader or below :data:`MIN_HEADWAY_SPEED`."""
    lead = leader(dense)
    front, _ = _fronts(dense)
    moving = speed(dense, step)
    ok = (lead >= 0) & (moving >= MIN_HEADWAY_SPEED)
    headway = np.full(lead.size, np.nan)
    headway[ok] = (front[lead[ok]] - front[ok]) / moving[ok]
    return headway


def lane_changes(dense: DenseTracks) -> np.ndarray:
    """Rows ``r`` whose lane differs from row ``r + 1``'s, both observed rows of one vehicle with
    known lanes (the switch happens between the two)."""
    lane = dense.lane
    ok = (_offset(dense)[1:] > 0) & dense.valid[1:] & dense.valid[:-1]
    ok &= (lane[1:] >= 0) & (lane[:-1] >= 0) & (lane[1:] != lane[:-1])
    return np.nonzero(ok)[0]


def lane_change_rate(dense: DenseTracks, first: np.ndarray, last: np.ndarray) -> np.ndarray:
    """Lane changes per hour in each window: the switches with both rows inside it, over its
    span (``last - first`` frames)."""
    marks = np.zeros(dense.valid.size, np.int64)
    marks[lane_changes(dense)] = 1
    count = np.concatenate(([0], np.cumsum(marks)))
    hours = (last - first) / dense.rate_hz / 3600.0
    return (count[last] - count[first]) / hours


def speed_oscillation(
    dense: DenseTracks, step: int, first: np.ndarray, last: np.ndarray
) -> np.ndarray:
    """Standard deviation of the speed over each window (m/s; its rows with a speed), the
    stop-and-go of the window: 0 at a steady speed; NaN with fewer than two speeds."""
    values = speed(dense, step)
    out = np.full(first.size, np.nan)
    for span in np.unique(last - first):
        same = np.nonzero(last - first == span)[0]
        for chunk in np.array_split(same, -(-same.size // WINDOW_CHUNK)):
            rows = values[first[chunk, None] + np.arange(span + 1)]
            known = np.isfinite(rows)
            n = known.sum(axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = np.where(known, rows, 0.0).sum(axis=1) / n
                spread = np.where(known, rows - mean[:, None], 0.0)
                std = np.sqrt((spread**2).sum(axis=1) / n)
            out[chunk] = np.where(n >= 2, std, np.nan)
    return out


def _crossing(level: float, before: float, after: float) -> float:
    """Where between two frames (0..1) a progress from ``before`` to ``after`` reaches
    ``level``."""
    return float(np.clip((level - before) / (after - before), 0.0, 1.0)) if after != before else 0.0


def lane_change_duration(dense: DenseTracks, changes: np.ndarray) -> np.ndarray:
    """Duration (s) of each lane change (rows of :func:`lane_changes`): the time its lateral move
    takes from 10 % to 90 % of its shift, over 0.8 (a move at a constant lateral speed over T s
    gives T). The move is looked for over :data:`CHANGE_REACH_S` either side of the switch, cut
    at the track's ends and half-way to the vehicle's previous and next switches: it starts at the
    position furthest against the change's direction before the switch and ends at the one
    furthest along it after. NaN where a position there is missing or the shift is under
    :data:`MIN_SHIFT_M` (the track ends mid-move)."""
    reach = round(CHANGE_REACH_S * dense.rate_hz)
    offset = _offset(dense)
    end = (dense.start + dense.length - 1)[_vehicle(dense)]
    out = np.full(changes.size, np.nan)
    for k, row in enumerate(changes):
        lo = max(row + 1 - reach, row - offset[row])
        hi = min(row + reach, end[row])
        if k and changes[k - 1] >= row - offset[row]:  # each switch owns the nearer frames
            lo = max(lo, (changes[k - 1] + row) // 2 + 1)
        if k + 1 < changes.size and changes[k + 1] <= end[row]:
            hi = min(hi, (row + changes[k + 1] + 1) // 2)
        x = np.where(dense.valid[lo : hi + 1], dense.pos[lo : hi + 1, 0], np.nan)
        if np.isnan(x).any():
            continue
        switch = row - lo  # x[switch] is the last position in the old lane
        sign = 1.0 if dense.lane[row + 1] > dense.lane[row] else -1.0  # lanes grow to the right
        start = sign * np.min(sign * x[: switch + 1])
        stop = sign * np.max(sign * x[switch + 1 :])
        if sign * (stop - start) < MIN_SHIFT_M:
            continue
        progress = (x - start) / (stop - start)
        i = int(np.nonzero(progress[: switch + 1] <= 0.1)[0][-1])
        j = i + 1 + int(np.nonzero(progress[i + 1 :] >= 0.9)[0][0])
        begin = i + _crossing(0.1, progress[i], progress[i + 1])
        finish = j - 1 + _crossing(0.9, progress[j - 1], progress[j])
        out[k] = (finish - begin) / dense.rate_hz / 0.8
    return out
