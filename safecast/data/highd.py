"""highD reader (``XX_tracks.csv`` + ``XX_tracksMeta.csv`` + ``XX_recordingMeta.csv``).

Published highD layout: 25 Hz, metres, image coordinates (``x`` right, ``y`` *down*); a track
row's ``x, y`` is the bounding box's upper-left corner, ``width`` its extent along ``x`` (the
vehicle's length) and ``height`` its extent along ``y``. ``drivingDirection`` 1 is the upper
carriageway driving left (-x), 2 the lower one driving right (+x). ``laneId`` numbers the marking
intervals from the top of the image over both carriageways: with ``U`` upper markings the upper
lanes are ``2..U``, ``U + 1`` is the median and the lower lanes start at ``U + 2``.

Geometry. The bounding box becomes its centre. Facing +x in a y-down image, the right-hand side
is +y; facing -x it is -y. So each direction becomes one :class:`Tracks` in its road frame:

* direction 2: ``Tracks.y = x_c``, ``Tracks.x = y_c - lower[0]``, ``lane = laneId - (U + 1)``;
* direction 1: ``Tracks.y = -x_c``, ``Tracks.x = upper[-1] - y_c``, ``lane = (U + 1) - laneId``.

Travel is +y, ``x`` grows to the right of travel from the carriageway's left (median-side)
marking, and lanes are 1 (leftmost, next to the median) .. n (rightmost), as NGSIM.

Windows are taken by frame number at the recording's ``frameRate`` (:func:`highd_window`): 5 Hz
model steps of ``frameRate / 5`` frames, CS-LSTM horizons, neighbours from
:func:`~safecast.data.samples.lane_neighbours` within ±90 ft. Splits are by vehicle id, 70/10/20,
drawn separately for each (recording, direction) track set.

Columns used, and what happens to a bad value (see :mod:`safecast.data.checks`):

* tracks ``frame``, ``id``, ``laneId``: NaN/inf → row dropped, counted; a non-integer or
  out-of-range value → :class:`DataFormatError` (file, line, field).
* tracks ``x``, ``y``, ``width``, ``height``, ``xVelocity``, ``xAcceleration``: NaN/inf → row
  dropped, counted (warning); a ``width`` or ``height`` <= 0 (no bounding box, its centre
  unknown) → row dropped, counted.
* a ``laneId`` that is no lane of the row's carriageway: the row keeps its position with lane -1,
  counted as flagged.
* tracksMeta ``id``, ``class``, ``drivingDirection`` and recordingMeta ``frameRate``, lane
  markings: every value must be valid (a bad one is an error naming file and line): they describe
  whole tracks or the recording, so no row could be dropped in their place.

Other errors, naming the file (and line): a missing meta file, a missing or doubled column, a
line with the wrong number of fields, a non-numeric field, an empty or header-only file, a
track id absent from (or doubled in) the meta file, a frame rate that does not divide to 5 Hz
and a tracks file with no usable row left. Duplicate (id, frame) rows are dropped (first kept)
and counted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from safecast.core.contract import AgentType
from safecast.data import cache
from safecast.data.checks import finite_rows, integer_ids
from safecast.data.datamodule import TrajectoryDataModule
from safecast.data.errors import DataFormatError, DropReport, log
from safecast.data.parsing import TextSource, numeric_columns, read_csv_table
from safecast.data.samples import NGSIM_NEIGHBOUR_RANGE_M, SampleSet, WindowConfig, build_samples
from safecast.data.tracks import MAX_ABS_VALUE, Tracks

MODEL_RATE_HZ = 5.0
MAX_FRAME_RATE_HZ = 1000.0
TRACK_COLUMNS = ("frame", "id", "x", "y", "width", "height", "xVelocity", "xAcceleration", "laneId")
META_COLUMNS = ("id", "class", "drivingDirection")
RECORDING_COLUMNS = ("frameRate", "upperLaneMarkings", "lowerLaneMarkings")
CLASS_TO_TYPE = {"car": AgentType.SMALL_VEHICLE, "truck": AgentType.BIG_VEHICLE}


def recording_name(tracks_path: Path) -> str:
    """``XX`` of ``XX_tracks.csv``."""
    if not tracks_path.name.endswith("_tracks.csv"):
        raise DataFormatError(tracks_path, "not a highD tracks file (expected XX_tracks.csv)")
    return tracks_path.name[: -len("_tracks.csv")]


def meta_paths(tracks_path: Path) -> tuple[Path, Path]:
    """``XX_tracksMeta.csv`` and ``XX_recordingMeta.csv`` beside ``XX_tracks.csv`` (must exist)."""
    tracks_path = Path(tracks_path)
    prefix = recording_name(tracks_path)
    found = []
    for kind in ("tracksMeta", "recordingMeta"):
        path = tracks_path.with_name(f"{prefix}_{kind}.csv")
        if not path.exists():
            raise DataFormatError(path, f"missing highD meta file required by {tracks_path.name}")
        found.append(path)
    return found[0], found[1]


def highd_window(frame_rate: float, source: Path | str = "recordingMeta") -> WindowConfig:
    """CS-LSTM windows at 5 Hz in raw frames of a ``frame_rate`` recording (25 Hz: step 5)."""
    if not 0 < frame_rate <= MAX_FRAME_RATE_HZ:
        raise DataFormatError(
            source, f"frameRate {frame_rate:g} Hz: expected a rate in (0, {MAX_FRAME_RATE_HZ:g}] Hz"
        )
    step = frame_rate / MODEL_RATE_HZ
    if abs(step - round(step)) > 1e-9:
        raise DataFormatError(
            source, f"frameRate {frame_rate:g} Hz does not divide to the {MODEL_RATE_HZ:g} Hz "
            "model rate (an integer number of frames per step is required)"
        )  # fmt: skip
    step = round(step)
    return WindowConfig(
        hist_len=16, fut_len=25, step=step, stride=step,
        neighbour_range_m=NGSIM_NEIGHBOUR_RANGE_M, lat_window=round(4 * frame_rate),
        lon_past=round(3 * frame_rate), lon_future=round(5 * frame_rate),
    )  # fmt: skip


def read_highd(tracks_path: Path | str) -> tuple[list[Tracks], DropReport, float]:
    """One recording as [direction 1, direction 2] tracks (those present), its drops and rate."""
    tracks_path = Path(tracks_path)
    tracks_meta, recording_meta = meta_paths(tracks_path)
    rate, upper, lower = _recording(recording_meta)
    classes, directions = _tracks_meta(tracks_meta)
    rows, report = _track_rows(tracks_path)

    vid = rows["id"].to_numpy().astype(np.int64)
    meta_index = np.searchsorted(directions.index.to_numpy(), vid)
    meta_index = np.clip(meta_index, 0, len(directions) - 1)
    unknown = directions.index.to_numpy()[meta_index] != vid
    if unknown.any():
        raise DataFormatError(
            tracks_meta, f"track id {vid[unknown][0]} of {tracks_path.name} has no row here"
        )
    direction = directions.to_numpy()[meta_index]
    agent_type = classes.to_numpy()[meta_index]
    x_c = rows["x"].to_numpy() + rows["width"].to_numpy() / 2
    y_c = rows["y"].to_numpy() + rows["height"].to_numpy() / 2
    median = upper.size + 1
    lane_id = rows["laneId"].to_numpy().astype(np.int64)

    out = []
    for code, sign, lateral_origin, n_lanes in ((1, -1.0, upper[-1], upper.size - 1),
                                                (2, 1.0, lower[0], lower.size - 1)):  # fmt: skip
        part = direction == code
        if not part.any():
            continue
        lane = sign * (lane_id[part] - median)
        off = (lane < 1) | (lane > n_lanes)
        report.flag(f"laneId no lane of direction {code}: lane unknown (-1)", int(off.sum()))
        out.append(Tracks(
            name=f"{recording_name(tracks_path)}_dir{code}", rate_hz=rate,
            vehicle=vid[part], frame=rows["frame"].to_numpy().astype(np.int64)[part],
            x=sign * (y_c[part] - lateral_origin), y=sign * x_c[part],
            lane=np.where(off, -1, lane).astype(np.int64), agent_type=agent_type[part],
            speed=sign * rows["xVelocity"].to_numpy()[part],
            accel=sign * rows["xAcceleration"].to_numpy()[part],
            veh_length=rows["width"].to_numpy()[part], veh_width=rows["height"].to_numpy()[part],
            source=str(tracks_path),
        ))  # fmt: skip
    return out, report, rate


def _track_rows(path: Path) -> tuple[pd.DataFrame, DropReport]:
    """The used columns of the tracks file, bad rows dropped and counted (module docstring)."""
    source = TextSource.read(path, "highD track rows", header_lines=1)
    rows = _read_csv(source, TRACK_COLUMNS)
    report = DropReport(source=str(path), total_rows=len(rows))
    rows = rows.loc[finite_rows(rows.to_numpy(np.float64), TRACK_COLUMNS, report)]
    for column in ("frame", "id", "laneId"):
        integer_ids(rows[column].to_numpy(), column, source.error, rows.index.to_numpy())
    no_box = ((rows["width"] <= 0) | (rows["height"] <= 0)).to_numpy()
    report.drop("width or height <= 0 (bounding box centre unknown)", int(no_box.sum()))
    rows = rows.loc[~no_box]
    dup = rows.duplicated(subset=["id", "frame"], keep="first").to_numpy()
    report.drop("duplicate (id, frame), first kept", int(dup.sum()))
    rows = rows.loc[~dup]
    report.require_rows(len(rows))
    return rows, report


def _recording(path: Path) -> tuple[float, np.ndarray, np.ndarray]:
    source = TextSource.read(path, "a highD recording row", header_lines=1)
    meta = _read_csv(source, RECORDING_COLUMNS, numeric=("frameRate",))
    if len(meta) != 1:
        raise DataFormatError(path, f"expected one recording row, found {len(meta)}")
    markings = []
    for column in ("upperLaneMarkings", "lowerLaneMarkings"):
        text = str(meta[column].iloc[0])
        try:
            values = np.array([float(v) for v in text.split(";")])
        except ValueError:
            raise DataFormatError(
                path, f"{column}: expected ';'-separated numbers, found {text!r}", 2
            ) from None
        if values.size < 2 or not np.all(np.diff(values) > 0) or not _plausible(values):
            raise DataFormatError(
                path, f"{column}: expected >= 2 increasing finite values, got {text!r}", 2
            )
        markings.append(values)
    rate = float(meta["frameRate"].iloc[0])
    highd_window(rate, path)
    return rate, markings[0], markings[1]


def _plausible(values: np.ndarray) -> bool:
    return bool(np.all(np.abs(values) <= MAX_ABS_VALUE))


def _tracks_meta(path: Path) -> tuple[pd.Series, pd.Series]:
    """Agent type and driving direction per track id (index sorted)."""
    source = TextSource.read(path, "highD track meta rows", header_lines=1)
    meta = _read_csv(source, META_COLUMNS, numeric=("id", "drivingDirection"))
    kind = meta["class"].astype(str).str.strip().str.lower()
    checks = (
        ("id", ~np.isfinite(meta["id"]), "a number"),
        ("class", ~kind.isin(list(CLASS_TO_TYPE)), "Car or Truck"),
        ("drivingDirection", ~meta["drivingDirection"].isin([1, 2]), "1 or 2"),
        ("id", meta["id"].duplicated(), "each track id once"),
    )
    for column, bad, expected in checks:
        if bad.any():
            row = int(np.argmax(bad.to_numpy()))
            raise source.error(
                f"{column}: expected {expected}, found {meta[column].iloc[row]!r}", row
            )
    ids = integer_ids(meta["id"].to_numpy(), "id", source.error, meta.index.to_numpy())
    types = kind.map({k: int(v) for k, v in CLASS_TO_TYPE.items()}).to_numpy(np.int64)
    order = np.argsort(ids)
    directions = pd.Series(meta["drivingDirection"].to_numpy(np.int64)[order], index=ids[order])
    return pd.Series(types[order], index=ids[order]), directions


def _read_csv(
    source: TextSource, columns: Sequence[str], numeric: Sequence[str] | None = None
) -> pd.DataFrame:
    """``columns`` of a comma-separated file with header; ``numeric`` (default all) as floats."""
    frame = read_csv_table(source, columns)[list(columns)].copy()
    numeric_columns(source, frame, columns if numeric is None else numeric)
    return frame


class HighDDataModule(TrajectoryDataModule):
    """highD recordings (``paths``: directories, globs or ``XX_tracks.csv`` files).

    Each ``XX_tracks.csv`` needs ``XX_tracksMeta.csv`` and ``XX_recordingMeta.csv`` beside it.
    ``window=None`` derives CS-LSTM windows from each recording's ``frameRate``
    (:func:`highd_window`: 25 Hz → step 5, one sample per vehicle and 5 Hz step); an explicit
    ``window`` is used verbatim, in raw frames. Split: by vehicle id, 70/10/20, per
    (recording, direction).
    """

    reader_name = "highd"
    raw_rate_hz = 25.0
    file_patterns = ("*_tracks.csv",)
    file_kind = "highD XX_tracks.csv files"

    def __init__(self, window: WindowConfig | None = None, **kwargs: Any) -> None:
        super().__init__(window=window or highd_window(25.0), **kwargs)
        self.derive_window = window is None

    @property
    def model_rate_hz(self) -> float:
        """5 Hz for derived windows, whatever each recording's ``frameRate``; an explicit window
        counts raw frames of highD's 25 Hz."""
        return MODEL_RATE_HZ if self.derive_window else super().model_rate_hz

    def cache_settings(self, path: Path) -> dict[str, object]:
        return {
            "window": "from frameRate" if self.derive_window else asdict(self.window),
            "meta": [cache.file_digest(p) for p in meta_paths(path)],
        }

    def build_file(self, path: Path) -> tuple[list[SampleSet], dict[str, object]]:
        tracks, report, rate = read_highd(path)
        window = highd_window(rate, meta_paths(path)[1]) if self.derive_window else self.window
        sets = [build_samples(t, window) for t in tracks]
        log.debug("%s: %d rows kept, %d samples", path, report.kept_rows, sum(map(len, sets)))
        return sets, {"drops": report.to_dict(), "frame_rate": rate}
