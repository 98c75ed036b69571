"""Sample building for recordings without lane ids, in world coordinates (ApolloScape).

Where the highway readers place neighbours by lane and label maneuvers by lane changes and
speed (``safecast.data.samples``), these work from positions alone: the target frame's heading
from the target's recent displacement, the lateral maneuver from its target-frame lateral
displacement ahead, the longitudinal one from the ratio of path speeds ahead and behind, and
the neighbours as every object within a radius at ``t``.
"""

from __future__ import annotations

import numpy as np

from safecast.core.contract import LatManeuver, LonManeuver
from safecast.data.samples import WindowConfig, gather_ranges
from safecast.data.tracks import DenseTracks


def observed_points(dense: DenseTracks) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(dense row, object, frame) of every observed point, in the dense layout's order."""
    rows = np.nonzero(dense.valid)[0]
    veh = np.repeat(np.arange(dense.first.size), dense.length)[rows]
    return rows, veh, dense.first[veh] + rows - dense.start[veh]


def travel_heading(
    dense: DenseTracks, veh: np.ndarray, frame: np.ndarray, config: WindowConfig, min_disp: float
) -> np.ndarray:
    """Angle ``a`` with ``R(a) d = (0, |d|)`` for the shortest recent displacement ``d`` (>= min).

    Candidates are ``p(t) - p(t - k * step)`` for k = 1..hist_len-1; none long enough → 0.
    """
    now = dense.pos[dense.rows(veh, frame)[0]]
    lags = config.step * np.arange(1, config.hist_len)
    rows, ok = dense.rows(veh[:, None], frame[:, None] - lags[None, :])
    disp = now[:, None, :] - dense.pos[rows]
    long_enough = ok & (np.hypot(disp[..., 0], disp[..., 1]) >= min_disp)
    pick = np.argmax(long_enough, axis=1)
    d = disp[np.arange(veh.size), pick]
    angle = np.pi / 2 - np.arctan2(d[:, 1], d[:, 0])
    angle = np.where(long_enough.any(axis=1), angle, 0.0)
    return np.arctan2(np.sin(angle), np.cos(angle))


def lateral_from_displacement(
    dense: DenseTracks,
    veh: np.ndarray,
    frame: np.ndarray,
    heading: np.ndarray,
    config: WindowConfig,
    threshold: float,
) -> np.ndarray:
    """Left/right when the target-frame x at ``t + lat_window`` (the last observed point up to
    it, for a partial window) is beyond ∓/± threshold."""
    now = dense.pos[dense.rows(veh, frame)[0]]
    ahead = np.arange(1, config.lat_window + 1)
    rows, ok = dense.rows(veh[:, None], frame[:, None] + ahead[None, :])
    last = ok.shape[1] - 1 - np.argmax(ok[:, ::-1], axis=1)
    end = np.where(ok.any(axis=1)[:, None], dense.pos[rows[np.arange(veh.size), last]], now)
    d = end - now
    x = np.cos(heading) * d[:, 0] - np.sin(heading) * d[:, 1]
    lat = np.full(veh.size, int(LatManeuver.KEEP), np.int64)
    lat[x < -threshold] = LatManeuver.LEFT
    lat[x > threshold] = LatManeuver.RIGHT
    return lat


def _path_speed(
    dense: DenseTracks, veh: np.ndarray, frames: np.ndarray, rate_hz: float
) -> np.ndarray:
    """Path length through the observed points of ``frames [S, K]`` over the time from the
    first to the last of them (m/s); 0 with fewer than two observed points."""
    rows, ok = dense.rows(veh[:, None], frames)
    pos = dense.pos[rows]
    k = np.arange(frames.shape[1])
    last_seen = np.maximum.accumulate(np.where(ok, k, -1), axis=1)
    first = np.argmax(ok, axis=1)
    fill = np.where(last_seen >= 0, last_seen, first[:, None])
    pos = np.take_along_axis(pos, fill[..., None], axis=1)
    steps = np.diff(pos, axis=1)
    length = np.hypot(steps[..., 0], steps[..., 1]).sum(axis=1)
    span = (last_seen[:, -1] - first) / rate_hz
    return np.where(span > 0, length / np.where(span > 0, span, 1.0), 0.0)


def longitudinal_from_path_speed(
    dense: DenseTracks, veh: np.ndarray, frame: np.ndarray, config: WindowConfig, v0: float
) -> np.ndarray:
    """Speed ratio over ``t..t+lon_future`` vs ``t-lon_past..t`` (path speeds through the
    observed points, floored at v0)."""
    past = frame[:, None] + np.arange(-config.lon_past, 1)[None, :]
    fut = frame[:, None] + np.arange(0, config.lon_future + 1)[None, :]
    v_past = _path_speed(dense, veh, past, dense.rate_hz)
    v_fut = _path_speed(dense, veh, fut, dense.rate_hz)
    ratio = np.maximum(v_fut, v0) / np.maximum(v_past, v0)
    lon = np.full(veh.size, int(LonManeuver.CONSTANT), np.int64)
    lon[ratio < config.decel_ratio] = LonManeuver.DECELERATE
    lon[ratio > config.accel_ratio] = LonManeuver.ACCELERATE
    return lon


def radius_neighbours(
    dense: DenseTracks, veh: np.ndarray, frame: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Objects present at ``t`` within ``radius`` of the target (CSR, nearest first).

    Vectorised: valid rows sorted by the key ``frame rank * span + x``; each sample's candidates
    are one ``searchsorted`` range of that order (|dx| <= radius), then filtered by distance.
    The rank of the frame among the frames present, not the frame id, keeps keys exact.
    """
    n = veh.size
    rows, row_veh, row_frame = observed_points(dense)
    if rows.size == 0 or n == 0:
        return np.zeros(n + 1, np.int64), np.zeros(0, np.int32)
    row_x = dense.pos[rows, 0]
    x0 = row_x.min() - radius - 1.0
    span = float(np.ptp(row_x)) + 2 * radius + 2.0
    frames, rank = np.unique(row_frame, return_inverse=True)
    row_key = rank * span + (row_x - x0)
    order = np.argsort(row_key, kind="stable")
    sorted_key = row_key[order]
    t_pos = dense.pos[dense.rows(veh, frame)[0]]
    t_key = np.searchsorted(frames, frame) * span + (t_pos[:, 0] - x0)
    lo = np.searchsorted(sorted_key, t_key - radius, side="left")
    hi = np.searchsorted(sorted_key, t_key + radius, side="right")
    ptr, cand = gather_ranges(lo[:, None], hi[:, None], row_veh[order], veh)
    owner = np.repeat(np.arange(n), np.diff(ptr))
    offset = dense.pos[dense.rows(cand, frame[owner])[0]] - t_pos[owner]
    dist = np.hypot(offset[:, 0], offset[:, 1])
    near = dist <= radius
    owner, cand, dist = owner[near], cand[near], dist[near]
    nearest = np.lexsort((dist, owner))
    ptr = np.concatenate(([0], np.cumsum(np.bincount(owner, minlength=n))))
    return ptr.astype(np.int64), cand[nearest].astype(np.int32)
