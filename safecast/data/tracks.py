"""Canonical trajectories of one recording and their dense, frame-indexed layout.

Every reader turns its format into a :class:`Tracks` table (SI units, one row per vehicle and
frame, sorted, unique). :func:`densify` lays each vehicle's rows out contiguously from its first
to its last frame, so the row of (vehicle, frame) is found by arithmetic — windows are taken by
*frame number*, never by row index, and missing frames are holes in the valid mask.

Bounded by construction: before allocating, :func:`densify` checks the tracks against
:class:`TrackLimits` and raises a :class:`DataFormatError` naming the file and the vehicle for
a non-finite or implausibly large value (``|x|``, ``|y|``, speed or acceleration above
``MAX_ABS_VALUE``, far beyond any recording area; float32 features still resolve 0.1 m there),
a track longer than ``max_track_s``, a gap inside one track longer than ``max_gap_s``, or holes
that would make the layout more than ``MAX_FILL`` times the rows (plus ``FILL_SLACK``). So one
row at frame 10⁹ is an error, not tens of gigabytes.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from safecast.core.contract import AgentType
from safecast.data.errors import DataFormatError

MAX_ABS_VALUE = 1e6
MAX_FILL = 4
FILL_SLACK = 100_000


@dataclass(frozen=True)
class TrackLimits:
    """Longest plausible track and longest gap inside one track, in seconds.

    The defaults are far beyond the public data sets (NGSIM periods last 15 min, highD
    recordings about 17 min; the longest ApolloScape gap is 7 s) and only stop outliers.
    """

    max_track_s: float = 3600.0
    max_gap_s: float = 60.0


ROW_ATTRIBUTES = (
    "vehicle", "frame", "x", "y", "lane", "agent_type", "speed", "accel", "veh_length", "veh_width",
)  # fmt: skip
"""The per-row arrays of :class:`Tracks` (reordered together)."""


@dataclass
class Tracks:
    """One recording's trajectories in the road (or world) frame, SI units.

    ``x`` is lateral (increasing to the right of travel for highway data), ``y`` longitudinal;
    ``lane`` increases to the right of travel (NGSIM: lane 1 is the leftmost), -1 if unknown.
    ``speed``/``accel`` are optional per-row values from the source, used only where a
    velocity cannot be differenced (a vehicle's first frame). ``veh_length``/``veh_width`` are
    the optional per-row bounding-box size (m; NaN or <= 0 where unknown), scored only (the
    collision rate); ``front_reference``: the positions are the box's front centre (NGSIM's
    convention), not its centre. ``source`` is the file the rows come from (named in errors).
    """

    name: str
    rate_hz: float
    vehicle: np.ndarray
    frame: np.ndarray
    x: np.ndarray
    y: np.ndarray
    lane: np.ndarray
    agent_type: np.ndarray
    speed: np.ndarray | None = None
    accel: np.ndarray | None = None
    veh_length: np.ndarray | None = None
    veh_width: np.ndarray | None = None
    front_reference: bool = False
    source: str = ""

    def __post_init__(self) -> None:
        order = np.lexsort((self.frame, self.vehicle))
        if not np.all(order == np.arange(order.size)):
            for attr in ROW_ATTRIBUTES:
                value = getattr(self, attr)
                if value is not None:
                    setattr(self, attr, value[order])
        same = (np.diff(self.vehicle) == 0) & (np.diff(self.frame) == 0)
        if same.any():
            raise ValueError(f"{self.name}: duplicate (vehicle, frame) rows reach Tracks")

    def __len__(self) -> int:
        return int(self.vehicle.size)


@dataclass
class DenseTracks:
    """Per-vehicle contiguous frame blocks; row of (v, f) = start[v] + f - first[v]."""

    name: str
    rate_hz: float
    vehicle_id: np.ndarray  # [V] source ids
    vehicle_type: np.ndarray  # [V] AgentType (most frequent over the track)
    vehicle_size: np.ndarray  # [V, 3] float32 length, width (m; median over the track; 0 unknown)
    # and the distance back from the recorded position to the box centre (length / 2 for
    # front-centre positions, else 0)
    start: np.ndarray  # [V] first dense row
    first: np.ndarray  # [V] first frame
    length: np.ndarray  # [V] frames from first to last inclusive
    valid: np.ndarray  # [D] bool
    pos: np.ndarray  # [D, 2] float64 x, y (NaN where invalid)
    kin: np.ndarray  # [D, 6] float32 x, y, vx, vy, ax, ay (0 where invalid)
    lane: np.ndarray  # [D] int16, -1 where invalid/unknown

    def rows(self, veh: np.ndarray, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dense rows for vehicle indices and frames (broadcast); returns (rows, inside)."""
        offset = frame - self.first[veh]
        inside = (offset >= 0) & (offset < self.length[veh])
        rows = np.where(inside, self.start[veh] + offset, 0)
        return rows, inside & self.valid[rows]


def track_signatures(dense: DenseTracks) -> np.ndarray:
    """One 64-bit signature per vehicle of ``dense`` (``[V]`` uint64): a hash of its observed
    positions to the centimetre and of which frames of its span they fill — what the recording
    says of the vehicle, not how the file is written: a copy re-saved with other line endings,
    under another name, with other vehicle ids or shifted frame numbers, or cut so that the
    vehicle's whole track is kept, gives the same signature (the seen-data guard compares
    them)."""
    centimetres = np.where(dense.valid[:, None], np.round(dense.pos * 100), 0).astype(np.int64)
    out = np.empty(dense.vehicle_id.size, np.uint64)
    for k, (start, length) in enumerate(zip(dense.start, dense.length, strict=True)):
        rows = slice(int(start), int(start + length))
        digest = hashlib.blake2b(dense.valid[rows].tobytes(), digest_size=8)
        digest.update(centimetres[rows].tobytes())
        out[k] = int.from_bytes(digest.digest(), "little")
    return out


def densify(tracks: Tracks, diff_frames: int, limits: TrackLimits = TrackLimits()) -> DenseTracks:
    """Lay tracks out per vehicle and compute velocities/accelerations by backward differences.

    Velocity at frame f is (p(f) - p(f - diff_frames)) / (diff_frames / rate): backward only, so
    no feature of the last observed step looks into the future. A vehicle's first frames, where
    no earlier frame exists, take the source's speed along travel (or 0) and its acceleration.
    The tracks are checked against ``limits`` first (module docstring).
    """
    check_values(tracks)
    veh_ids, first_row, counts = np.unique(tracks.vehicle, return_index=True, return_counts=True)
    last_row = first_row + counts - 1
    first = tracks.frame[first_row]
    length = tracks.frame[last_row] - first + 1
    check_spans(tracks, veh_ids, counts, length, limits)
    start = np.concatenate(([0], np.cumsum(length)[:-1]))
    v_index = np.repeat(np.arange(veh_ids.size), counts)
    rows = start[v_index] + tracks.frame - first[v_index]
    n_dense = int(length.sum())

    valid = np.zeros(n_dense, bool)
    valid[rows] = True
    pos = np.full((n_dense, 2), np.nan)
    pos[rows, 0] = tracks.x
    pos[rows, 1] = tracks.y
    lane = np.full(n_dense, -1, np.int16)
    lane[rows] = tracks.lane

    dt = diff_frames / tracks.rate_hz
    dense_veh = np.repeat(np.arange(veh_ids.size), length)
    offset = np.arange(n_dense) - start[dense_veh]
    vel = _backward_diff(pos, offset, diff_frames, dt)
    acc = _backward_diff(vel, offset, diff_frames, dt)
    fallback_v = np.zeros((n_dense, 2))
    fallback_a = np.zeros((n_dense, 2))
    if tracks.speed is not None:
        fallback_v[rows, 1] = tracks.speed
    if tracks.accel is not None:
        fallback_a[rows, 1] = tracks.accel
    vel = np.where(np.isnan(vel), fallback_v, vel)
    acc = np.where(np.isnan(acc), fallback_a, acc)

    kin = np.concatenate([pos, vel, acc], axis=1)
    kin[~valid] = 0.0
    types = _majority(v_index, tracks.agent_type, veh_ids.size)
    sizes = (tracks.veh_length, tracks.veh_width)
    box_length, box_width = (_median_size(v_index, v, veh_ids.size) for v in sizes)
    back = box_length / 2 if tracks.front_reference else np.zeros_like(box_length)
    size = np.stack([box_length, box_width, back], axis=1)
    return DenseTracks(
        name=tracks.name,
        rate_hz=tracks.rate_hz,
        vehicle_id=veh_ids.astype(np.int64),
        vehicle_type=types,
        vehicle_size=size,
        start=start.astype(np.int64),
        first=first.astype(np.int64),
        length=length.astype(np.int64),
        valid=valid,
        pos=pos,
        kin=kin.astype(np.float32),
        lane=lane,
    )


def _error(tracks: Tracks, what: str) -> DataFormatError:
    return DataFormatError(tracks.source or tracks.name, what)


def check_values(tracks: Tracks) -> None:
    """Positions (and source speeds/accelerations) finite and within ``MAX_ABS_VALUE``."""
    for name in ("x", "y", "speed", "accel"):
        value = getattr(tracks, name)
        if value is None:
            continue
        bad = ~(np.abs(value) <= MAX_ABS_VALUE)
        if bad.any():
            at = int(np.argmax(bad))
            raise _error(
                tracks, f"vehicle {tracks.vehicle[at]}, frame {tracks.frame[at]}: {name} = "
                f"{value[at]:.6g} (SI) is not finite or beyond the plausible ±{MAX_ABS_VALUE:g}",
            )  # fmt: skip


def check_spans(
    tracks: Tracks, veh_ids: np.ndarray, counts: np.ndarray, length: np.ndarray,
    limits: TrackLimits,
) -> None:  # fmt: skip
    """Track lengths, gaps inside tracks and total holes within limits (module docstring)."""
    if not veh_ids.size:
        return
    longest = int(np.argmax(length))
    if length[longest] > limits.max_track_s * tracks.rate_hz:
        raise _error(
            tracks, f"vehicle {veh_ids[longest]}: track spans {length[longest]} frames "
            f"({length[longest] / tracks.rate_hz:.6g} s), beyond the plausible "
            f"{limits.max_track_s:g} s (an outlier frame id?)",
        )  # fmt: skip
    step = np.diff(tracks.frame)
    inside = np.diff(tracks.vehicle) == 0
    gap = np.where(inside, step, 0)
    widest = int(np.argmax(gap)) if gap.size else 0
    if gap.size and gap[widest] - 1 > limits.max_gap_s * tracks.rate_hz:
        raise _error(
            tracks, f"vehicle {tracks.vehicle[widest]}: no row from frame "
            f"{tracks.frame[widest]} to {tracks.frame[widest + 1]} "
            f"({(gap[widest] - 1) / tracks.rate_hz:.6g} s), beyond the plausible "
            f"{limits.max_gap_s:g} s gap inside one track",
        )  # fmt: skip
    if length.sum() > MAX_FILL * len(tracks) + FILL_SLACK:
        missing = length - counts
        worst = int(np.argmax(missing))
        raise _error(
            tracks, f"tracks have {int(missing.sum())} missing frames inside them for "
            f"{len(tracks)} rows; vehicle {veh_ids[worst]} misses {missing[worst]} of its "
            f"{length[worst]} frames",
        )  # fmt: skip


def _backward_diff(values: np.ndarray, offset: np.ndarray, lag: int, dt: float) -> np.ndarray:
    out = np.full_like(values, np.nan)
    has_prev = offset >= lag
    idx = np.nonzero(has_prev)[0]
    out[idx] = (values[idx] - values[idx - lag]) / dt
    return out


def _majority(groups: np.ndarray, values: np.ndarray, n_groups: int) -> np.ndarray:
    """Most frequent value per group (ties to the smaller code)."""
    codes = np.arange(len(AgentType))
    counts = np.zeros((n_groups, codes.size), np.int64)
    np.add.at(counts, (groups, np.clip(values, 0, codes.size - 1)), 1)
    return counts.argmax(axis=1).astype(np.int64)


def _median_size(v_index: np.ndarray, values: np.ndarray | None, n: int) -> np.ndarray:
    """Per-vehicle median of the known (finite, > 0) ``values``, ``[n]`` float32; 0 where a
    vehicle has none."""
    out = np.zeros(n, np.float32)
    if values is None:
        return out
    known = np.isfinite(values) & (values > 0)
    if not known.any():
        return out
    veh, vals = v_index[known], values[known]
    order = np.lexsort((vals, veh))
    veh, vals = veh[order], vals[order]
    ids, begin, counts = np.unique(veh, return_index=True, return_counts=True)
    low, high = vals[begin + (counts - 1) // 2], vals[begin + counts // 2]
    out[ids] = (low + high) / 2
    return out
