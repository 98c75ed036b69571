"""ApolloScape trajectory reader (``frame_id object_id object_type x y z length width height
heading``, space separated, 2 Hz, metres, world frame) and its DataModule.

Samples: 6 observed + 6 future points at 2 Hz (step 1 frame), every frame. A target is an
object of type 1-4 observed at all 12 points of its window ("full window"); type 5 (others) is
a neighbour, never a scored target. Neighbours are all objects present at ``t`` within
``radius_m`` (default 30 m, about three car lengths of a busy urban junction arm; on the real
files a median of 7, mean of 9 agents) of the target, nearest first.

Target frame. The file's heading column is not a travel direction in the world frame: on the
real training files it is off by more than 90° from the direction of the next 3 s for 37-52 %
of moving objects (clustered at 0 and ±π), while the displacement over the last observed step
is within 0.02-0.10 rad (median) of it for every type. So the heading comes from
displacement: the direction of ``p(t) - p(t - k)`` for the smallest ``k`` (1..5 steps) whose
displacement is at least ``heading_min_disp_m`` (0.5 m; standing objects jitter by ~0.06 m per
step, median). An object that did not move that far over its history keeps the world axes
(angle 0). The angle ``a`` satisfies ``R(a) @ d = (0, |d|)``: travel maps to +y.

Maneuvers (no lane ids; ``lane`` is -1 everywhere): lateral from the target-frame lateral
displacement ``x`` of the last future point (3 s): ``x < -lat_threshold_m`` left,
``x > lat_threshold_m`` right, else keep (1.0 m: a full lane change is ~3.5 m, a turn much
more). Longitudinal from the path-speed ratio ``r = max(v_fut, v0) / max(v_past, v0)`` over the
future (3 s) and the history (2.5 s) with ``v0 = min_speed_m_s`` (0.5 m/s) so standing objects
are "constant": ``r < 0.8`` decelerate, ``r > 1.25`` accelerate.

Split by file (each file an independent recording): a seeded permutation of the sorted file
names, 70/10/20, so no sample's window reaches into another split.

Columns used, and what happens to a bad value (see :mod:`safecast.data.checks`):

* ``frame_id``, ``object_id``, ``object_type``: NaN/inf → row dropped, counted; a non-integer or
  out-of-range value, an unknown object type (not 1-5) and frames that decrease down the file
  → :class:`DataFormatError` naming file and line.
* ``x``, ``y``: NaN/inf → row dropped, counted (warning).
* ``length``, ``width``: the object's box, scored only (collision rate); NaN, inf or <= 0 is
  an unknown size (the object is left out of that metric).
* ``z``, ``height``, ``heading`` are not used: any number, NaN included, is kept.

Other errors naming file and line: an empty file, a line with the wrong number of fields, a
non-numeric field, and a file with no usable row left. Duplicate (frame, object) rows are
dropped (first kept) and counted. Missing frames are holes: windows are by frame number. Known
artefact of the real files, kept: about 6 % of frame transitions are longer than 0.5 s (every
object jumps by 2-3x its usual step), which shows up as speed spikes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from safecast.core.contract import AgentType
from safecast.core.errors import require
from safecast.data.checks import finite_rows, integer_ids
from safecast.data.datamodule import TrajectoryDataModule
from safecast.data.errors import DropReport, log
from safecast.data.parsing import TextSource, read_table
from safecast.data.samples import (
    SampleSet,
    WindowConfig,
    candidate_times,
    file_splits,
    target_split,
)
from safecast.data.tracks import DenseTracks, Tracks, densify
from safecast.data.world_samples import (
    lateral_from_displacement,
    longitudinal_from_path_speed,
    observed_points,
    radius_neighbours,
    travel_heading,
)

APOLLO_RATE_HZ = 2.0
COLUMNS = (
    "frame_id", "object_id", "object_type", "x", "y", "z", "length", "width", "height", "heading",
)  # fmt: skip
INTEGER_COLUMNS = ("frame_id", "object_id", "object_type")
USED = (*INTEGER_COLUMNS, "x", "y")
SCORED_TYPES = (
    AgentType.SMALL_VEHICLE, AgentType.BIG_VEHICLE, AgentType.PEDESTRIAN, AgentType.BICYCLE,
)  # fmt: skip


def apollo_window(radius_m: float = 30.0) -> WindowConfig:
    """6 + 6 points at 2 Hz; lateral label at the last future point, speed over both windows."""
    return WindowConfig(
        hist_len=6, fut_len=6, step=1, stride=1, neighbour_range_m=radius_m,
        lat_window=6, lon_past=5, lon_future=6,
    )  # fmt: skip


@dataclass(frozen=True)
class ApolloLabels:
    """Heading and maneuver thresholds (see the module docstring)."""

    lat_threshold_m: float = 1.0
    min_speed_m_s: float = 0.5
    heading_min_disp_m: float = 0.5


def read_apolloscape(path: Path | str) -> tuple[Tracks, DropReport]:
    """One trajectory file as world-frame :class:`Tracks` (lane -1) and its drop report."""
    path = Path(path)
    source = TextSource.read(path, f"rows of {' '.join(COLUMNS)}")
    rows = read_table(source, COLUMNS)
    report = DropReport(source=str(path), total_rows=len(rows))
    rows = rows.loc[finite_rows(rows[list(USED)].to_numpy(), USED, report)]
    report.require_rows(len(rows))
    index = rows.index.to_numpy()
    frame, vehicle, kind = (
        integer_ids(rows[c].to_numpy(), c, source.error, index) for c in INTEGER_COLUMNS
    )
    decreasing = np.diff(frame) < 0
    if decreasing.any():
        raise source.error(
            "frame_id decreases: frames must be in non-decreasing order",
            int(index[1:][decreasing][0]),
        )
    unknown = ~np.isin(kind, [int(t) for t in AgentType if t != AgentType.PAD])
    if unknown.any():
        raise source.error("object_type: expected 1-5 (ApolloScape codes)", int(index[unknown][0]))
    dup = pd.DataFrame({"f": frame, "v": vehicle}).duplicated(keep="first").to_numpy()
    report.drop("duplicate (frame_id, object_id), first kept", int(dup.sum()))
    keep = ~dup
    tracks = Tracks(
        name=path.stem, rate_hz=APOLLO_RATE_HZ, vehicle=vehicle[keep], frame=frame[keep],
        x=rows["x"].to_numpy()[keep], y=rows["y"].to_numpy()[keep],
        lane=np.full(int(keep.sum()), -1, np.int64), agent_type=kind[keep],
        veh_length=rows["length"].to_numpy(np.float64)[keep],
        veh_width=rows["width"].to_numpy(np.float64)[keep], source=str(path),
    )  # fmt: skip
    return tracks, report


def build_apollo_samples(
    tracks: Tracks,
    config: WindowConfig,
    labels: ApolloLabels = ApolloLabels(),
    targets: Literal["full", "partial", "last_frames"] = "full",
) -> SampleSet:
    """Targets of types 1-4 (``targets``: full windows, also partial ones (see
    :func:`partial_window_candidates`), or the challenge's history-only inputs (see
    :func:`sequence_end_candidates`)), radius neighbours, heading frame and maneuvers."""
    dense = densify(tracks, diff_frames=config.step, limits=config.limits)
    pick = {
        "full": full_window_candidates,
        "partial": partial_window_candidates,
        "last_frames": sequence_end_candidates,
    }[targets]
    veh, frame = pick(dense, config)
    heading = travel_heading(dense, veh, frame, config, labels.heading_min_disp_m)
    lat = lateral_from_displacement(dense, veh, frame, heading, config, labels.lat_threshold_m)
    lon = longitudinal_from_path_speed(dense, veh, frame, config, labels.min_speed_m_s)
    nbr_ptr, nbr = radius_neighbours(dense, veh, frame, config.neighbour_range_m)
    return SampleSet(dense, config, veh, frame, lat, lon, nbr_ptr, nbr, heading=heading)


def full_window_candidates(
    dense: DenseTracks, config: WindowConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(object, t) of scored types observed at every history and future point."""
    veh, frame = candidate_times(dense, config)
    scored = np.isin(dense.vehicle_type[veh], [int(t) for t in SCORED_TYPES])
    veh, frame = veh[scored], frame[scored]
    full = _observed_throughout(dense, veh, frame, config)
    return veh[full], frame[full]


def _observed_throughout(
    dense: DenseTracks, veh: np.ndarray, frame: np.ndarray, config: WindowConfig
) -> np.ndarray:
    """Is each (object, t) observed at every history and future point of its window?"""
    offsets = config.step * np.arange(1 - config.hist_len, config.fut_len + 1)
    return dense.rows(veh[:, None], frame[:, None] + offsets[None, :])[1].all(axis=1)


def partial_window_candidates(
    dense: DenseTracks, config: WindowConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(object, t) of scored types observed at ``t`` and ``t - step`` (the velocity the
    constant-velocity anchor needs) and at one future point at least; the other points may be
    missing (masked). Like GRIP++'s training on every object, this brings the objects that
    enter or leave the scene during a window into training; see :func:`full_windows`."""
    _, veh, frame = observed_points(dense)
    ok = np.isin(dense.vehicle_type[veh], [int(t) for t in SCORED_TYPES])
    ok &= frame % config.stride == 0
    ok &= dense.rows(veh, frame - config.step)[1]
    ahead = config.step * np.arange(1, config.fut_len + 1)
    ok &= dense.rows(veh[:, None], frame[:, None] + ahead[None, :])[1].any(axis=1)
    return veh[ok], frame[ok]


def sequence_end_candidates(
    dense: DenseTracks, config: WindowConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(object, t) of scored types present at the last frame ``t`` of each sequence (a run of
    frames ``step`` apart) of a history-only file such as the challenge's
    ``prediction_test.txt``, whose considered objects are those of every sequence's last
    frame; no future point is needed."""
    _, veh, frame = observed_points(dense)
    present = np.unique(frame)
    last = ~np.isin(present + config.step, present)
    ok = np.isin(frame, present[last])
    ok &= np.isin(dense.vehicle_type[veh], [int(t) for t in SCORED_TYPES])
    return veh[ok], frame[ok]


def full_windows(sset: SampleSet) -> np.ndarray:
    """Per sample: is its target observed at every history and future point?"""
    return _observed_throughout(sset.dense, sset.target, sset.frame, sset.config)


class ApolloScapeDataModule(TrajectoryDataModule):
    """ApolloScape trajectory files (``paths``: directories of ``*.txt``, globs or files).

    ``radius_m`` sets the neighbour radius (it overrides ``window.neighbour_range_m``);
    ``lat_threshold_m``, ``min_speed_m_s`` and ``heading_min_disp_m`` are the label and heading
    thresholds of :class:`ApolloLabels`. ``stride``: frames between sample times (1 = every
    frame; 6 = one window per challenge block of 6 + 6 frames). Split: by file, seeded,
    70/10/20 of the files; ``val_split="vehicles"`` keeps the test files and draws validation
    from the vehicles of every other file instead (their share ``val / (train + val)`` of the
    ``split_fractions``), so checkpoint selection does not hang on a handful of files.
    ``train_targets="partial"`` also trains on the windows whose target is missing at some
    history or future points (:func:`partial_window_candidates`; the loss skips the missing
    future points); validation and test keep full windows only, so their scores are unchanged.
    ``history_only=True`` reads the files as the challenge's test inputs (history only, e.g.
    ``prediction_test.txt``): every sample is an object of the last frame of a sequence
    (:func:`sequence_end_candidates`), all in the test split, so ``safecast predict`` with the
    ApolloScape writer produces the result file to submit.
    """

    reader_name = "apolloscape"
    raw_rate_hz = APOLLO_RATE_HZ
    file_patterns = ("*.txt",)
    file_kind = "ApolloScape trajectory .txt files"

    def __init__(
        self,
        radius_m: float = 30.0,
        lat_threshold_m: float = 1.0,
        min_speed_m_s: float = 0.5,
        heading_min_disp_m: float = 0.5,
        stride: int | None = None,
        val_split: Literal["files", "vehicles"] = "files",
        train_targets: Literal["full", "partial"] = "full",
        history_only: bool = False,
        window: WindowConfig | None = None,
        **kwargs: Any,
    ) -> None:
        require(
            val_split in ("files", "vehicles"), "data.val_split", val_split,
            "'files' or 'vehicles'",
        )  # fmt: skip
        require(
            train_targets in ("full", "partial"), "data.train_targets", train_targets,
            "'full' or 'partial'",
        )  # fmt: skip
        window = replace(window or apollo_window(), neighbour_range_m=radius_m)
        if stride is not None:
            window = replace(window, stride=stride)
        super().__init__(window=window, **kwargs)
        self.labels = ApolloLabels(lat_threshold_m, min_speed_m_s, heading_min_disp_m)
        self.val_split = val_split
        self.train_targets = train_targets
        self.history_only = history_only
        self._file_split: dict[str, int] | None = None

    def cache_settings(self, path: Path) -> dict[str, object]:
        settings = {"window": asdict(self.window), "labels": asdict(self.labels)}
        if self.targets != "full":
            settings["targets"] = self.targets
        return settings

    @property
    def targets(self) -> Literal["full", "partial", "last_frames"]:
        return "last_frames" if self.history_only else self.train_targets

    def build_file(self, path: Path) -> tuple[list[SampleSet], dict[str, object]]:
        tracks, report = read_apolloscape(path)
        sset = build_apollo_samples(tracks, self.window, self.labels, self.targets)
        log.debug("%s: %d rows kept, %d samples", path, report.kept_rows, len(sset))
        return [sset], {"drops": report.to_dict()}

    def split_labels(self, sset: SampleSet, extra: dict[str, object]) -> np.ndarray:
        if self.history_only:
            return np.full(len(sset), 2, np.int8)
        train, val, test = self.split_fractions
        if self._file_split is None:
            names = [p.stem for p in self.source_files()]
            by_file = self.split_fractions if self.val_split == "files" else (1 - test, 0, test)
            self._file_split = file_splits(names, self.seed, by_file)
        code = self._file_split[sset.dense.name]
        if self.val_split == "files" or code == 2:
            return np.full(len(sset), code, np.int8)
        share = val / (train + val) if train + val > 0 else 0.0
        return target_split(sset, self.seed, (1 - share, share, 0))

    def scored(self, sset: SampleSet) -> np.ndarray | None:
        return full_windows(sset) if self.targets == "partial" else None
