"""NGSIM: the reader of raw ``trajectories-*.txt`` and the CSV export (feet → metres), and its
DataModule (which also reads CS-LSTM ``.mat`` files).

Raw files are 18 whitespace-separated columns without header (US-101 / I-80 layout); the CSV
export of the full data set has a header, extra columns (O_Zone, Location, ...) and column names
in varying case. Both become :class:`~safecast.data.tracks.Tracks`, one per recording.

Recordings. A raw file is one recording (one 15-minute period); ``Global_Time`` is not used.
The CSV export concatenates locations and, per location, periods, each with its own
``Vehicle_ID``/``Frame_ID`` numbering, so a CSV row's recording is keyed by (``Location``,
period). The period comes from the row's epoch offset ``Global_Time - 100 ms · Frame_ID``,
constant within a period: per location, the sorted offsets are cut where two consecutive ones
are more than ``PERIOD_GAP_MS`` apart, and each cut-out cluster holding at least
``MIN_PERIOD_SHARE`` of the location's rows is a period ``p0, p1, ...`` (in time order). Rows of a
smaller cluster (a jumped or corrupt ``Global_Time``) are dropped and counted, never a phantom
recording. Without a ``Global_Time`` column, each location is one period.

Columns used, and what happens to a bad value (see :mod:`safecast.data.checks`):

* ``Vehicle_ID``, ``Frame_ID``, ``v_Class``, ``Lane_ID``: NaN/inf → row dropped, counted; a
  non-integer or out-of-range value → :class:`DataFormatError` (file, line, field). A
  ``Lane_ID`` outside 0..99 keeps the row with lane -1, counted as flagged.
* ``Local_X``, ``Local_Y``, ``v_Vel``, ``v_Acc``: NaN/inf → row dropped, counted (warning).
* CSV only: ``Global_Time`` NaN/inf and an empty ``Location`` → row dropped, counted.
* CSV only, with ``locations`` given: rows of another ``Location`` (compared case-insensitively)
  → dropped, counted. The full export also holds the Lankershim and Peachtree arterials, urban
  traffic that a highway model should not be trained or tested on; a file holding none of the
  given locations is an error that names the locations it holds.
* Other columns are not used: any number (NaN included) is accepted.

Format errors, each naming the file and line: a line with a field count other than 18 (raw), a
non-numeric field, a CSV data line with another field count than the header, a missing CSV
column, two CSV columns naming the same field (also when they differ only in case), an empty or
header-only file, and a file with no usable row left after drops. Duplicate (vehicle, frame)
rows of a recording are dropped (first kept) and counted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from safecast.core.contract import AgentType
from safecast.core.ngsim_format import CLASS_TO_TYPE, FEET, NGSIM_RATE_HZ, RAW_COLUMNS
from safecast.data import cslstm_mat
from safecast.data.checks import finite_rows, integer_ids, plausible_lanes
from safecast.data.datamodule import TrajectoryDataModule
from safecast.data.errors import DataFormatError, DropReport, log
from safecast.data.parsing import TextSource, numeric_columns, read_csv_table, read_table
from safecast.data.samples import SampleSet, build_samples
from safecast.data.tracks import Tracks

REQUIRED = ("Vehicle_ID", "Frame_ID", "Local_X", "Local_Y", "v_Class", "v_Vel", "v_Acc", "Lane_ID")
ID_COLUMNS = ("Vehicle_ID", "Frame_ID", "v_Class", "Lane_ID")
PERIOD_GAP_MS = 60_000.0
MIN_PERIOD_SHARE = 0.01


def read_ngsim(
    path: Path | str, locations: Sequence[str] | None = None
) -> tuple[list[Tracks], DropReport]:
    """Read one NGSIM raw txt or CSV-export file into SI tracks (one per recording); a CSV
    export keeps only the rows of ``locations`` when given (a raw file has no location)."""
    path = Path(path)
    source = TextSource.read(path, "NGSIM trajectory rows")
    is_csv = source.head(1)[0][1].lstrip()[:1].isalpha()
    if is_csv:
        source = replace(source, header_lines=1)
    frame = _read_csv(source) if is_csv else read_table(source, RAW_COLUMNS)
    report = DropReport(source=str(path), total_rows=len(frame))
    frame = _usable_rows(source, frame, report, is_csv)
    if locations is not None and "Location" in frame:
        frame = _of_locations(path, frame, locations, report)
    recording = _recordings(frame, report) if is_csv else pd.Series("", index=frame.index)
    report.require_rows(int(recording.notna().sum()))
    tracks = []
    for key, part in frame.groupby(recording, sort=True):
        name = f"{path.stem}{key}"
        tracks.append(_to_tracks(name, str(path), part, report))
    return tracks, report


def _read_csv(source: TextSource) -> pd.DataFrame:
    """The used columns of a CSV export under their raw names (``Location`` kept if present)."""
    frame = read_csv_table(source, REQUIRED, case_insensitive=True)
    by_lower = {c.lower(): c for c in frame.columns}
    keep = {by_lower[c.lower()]: c for c in RAW_COLUMNS if c.lower() in by_lower}
    if "location" in by_lower:
        keep[by_lower["location"]] = "Location"
    frame = frame[list(keep)].rename(columns=keep)
    numeric_columns(source, frame, frame.columns.drop("Location", errors="ignore"))
    return frame


def _usable_rows(
    source: TextSource, frame: pd.DataFrame, report: DropReport, is_csv: bool
) -> pd.DataFrame:
    """Rows with every used value present and finite, ids checked (module docstring)."""
    if "Location" in frame:
        empty = frame["Location"].isna() | (frame["Location"].astype(str).str.strip() == "")
        report.drop("empty Location", int(empty.sum()))
        frame = frame.loc[~empty.to_numpy()]
    used = list(REQUIRED) + (["Global_Time"] if is_csv and "Global_Time" in frame else [])
    frame = frame.loc[finite_rows(frame[used].to_numpy(np.float64), used, report)]
    for column in ID_COLUMNS:
        values = frame[column].to_numpy(np.float64)
        integer_ids(values, column, source.error, frame.index.to_numpy())
    return frame


def _of_locations(
    path: Path, frame: pd.DataFrame, locations: Sequence[str], report: DropReport
) -> pd.DataFrame:
    """The rows whose ``Location`` is one of ``locations`` (case-insensitive); the others are
    dropped and counted."""
    location = frame["Location"].astype(str).str.strip().str.lower()
    keep = location.isin([name.strip().lower() for name in locations]).to_numpy()
    if not keep.any():
        raise DataFormatError(
            path,
            f"field Location: no row of data.locations {list(locations)}; "
            f"the file holds {sorted(location.unique())}",
        )
    report.drop("Location not in data.locations", int((~keep).sum()))
    return frame.loc[keep]


def _recordings(frame: pd.DataFrame, report: DropReport) -> pd.Series:
    """Recording suffix of each CSV row (``:location``, ``:pK``); NaN for rows of no period."""
    location = frame["Location"].astype(str) if "Location" in frame else None
    if "Global_Time" in frame:
        offset = (frame["Global_Time"] - 100.0 * frame["Frame_ID"]).to_numpy()
    else:
        offset = np.zeros(len(frame))
    period = np.empty(len(frame), np.int64)
    groups = {"": np.arange(len(frame))} if location is None else location.groupby(location).indices
    for rows in groups.values():
        period[rows] = _periods(offset[rows])
    report.drop("Global_Time matches no recording period (jumped clock?)", int((period < 0).sum()))
    label = pd.Series("", index=frame.index) if location is None else ":" + location
    if period.max(initial=0) > 0:
        label = label + ":p" + pd.Series(period, index=frame.index).astype(str)
    return label.where(period >= 0)


def _periods(offset: np.ndarray) -> np.ndarray:
    """Period number (time order) of each row of one location from its epoch offset; -1 for a
    row whose offset cluster holds less than ``MIN_PERIOD_SHARE`` of the rows."""
    values, inverse = np.unique(offset, return_inverse=True)
    cluster = np.concatenate(([0], np.cumsum(np.diff(values) > PERIOD_GAP_MS)))[inverse]
    genuine = np.bincount(cluster) >= MIN_PERIOD_SHARE * offset.size
    number = np.cumsum(genuine) - 1
    return np.where(genuine[cluster], number[cluster], -1)


def _to_tracks(name: str, source: str, frame: pd.DataFrame, report: DropReport) -> Tracks:
    dup = frame.duplicated(subset=["Vehicle_ID", "Frame_ID"], keep="first").to_numpy()
    report.drop("duplicate (Vehicle_ID, Frame_ID), first kept", int(dup.sum()))
    frame = frame.loc[~dup]
    v_class = frame["v_Class"].to_numpy().astype(np.int64)
    agent_type = np.full(v_class.shape, int(AgentType.OTHER), np.int64)
    for code, kind in CLASS_TO_TYPE.items():
        agent_type[v_class == code] = int(kind)
    lane = plausible_lanes(frame["Lane_ID"].to_numpy().astype(np.int64), "Lane_ID", report)
    return Tracks(
        name=name,
        rate_hz=NGSIM_RATE_HZ,
        vehicle=frame["Vehicle_ID"].to_numpy().astype(np.int64),
        frame=frame["Frame_ID"].to_numpy().astype(np.int64),
        x=frame["Local_X"].to_numpy() * FEET,
        y=frame["Local_Y"].to_numpy() * FEET,
        lane=lane,
        agent_type=agent_type,
        speed=frame["v_Vel"].to_numpy() * FEET,
        accel=frame["v_Acc"].to_numpy() * FEET,
        veh_length=_column(frame, "v_Length") * FEET,
        veh_width=_column(frame, "v_Width") * FEET,
        front_reference=True,
        source=source,
    )


def _column(frame: pd.DataFrame, name: str) -> np.ndarray:
    """``frame[name]`` (float64 once read), all NaN where a CSV export lacks it."""
    return frame[name].to_numpy() if name in frame else np.full(len(frame), np.nan)


class NGSIMDataModule(TrajectoryDataModule):
    """NGSIM US-101 / I-80 (10 Hz, feet on disk, metres inside), CS-LSTM windows at 5 Hz.

    ``paths``: raw ``trajectories-*.txt``, CSV exports or CS-LSTM ``.mat`` files, directories or
    globs. Raw and CSV recordings are split 70/10/20 by vehicle id; a ``.mat`` file keeps the
    split its name gives (``Train*``, ``Val*``, ``Test*``), as CS-LSTM's loaders do.
    ``locations`` (e.g. ``[us-101, i-80]``, as ``experiments/ngsim.yaml`` sets it) keeps only
    those ``Location`` values of a CSV export; null keeps every location.
    """

    reader_name = "ngsim"
    file_kind = "NGSIM trajectory files"

    def __init__(self, locations: Sequence[str] | None = None, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.locations = None if locations is None else list(locations)

    def cache_settings(self, path: Path) -> dict[str, object]:
        kept = {} if self.locations is None else {"locations": self.locations}
        return super().cache_settings(path) | kept

    def build_file(self, path: Path) -> tuple[list[SampleSet], dict[str, object]]:
        if path.suffix == ".mat":
            return cslstm_mat.read_samples(path, self.window)
        tracks, report = read_ngsim(path, self.locations)
        sets = [build_samples(t, self.window) for t in tracks]
        log.debug("%s: %d rows kept, %d samples", path, report.kept_rows, sum(map(len, sets)))
        return sets, {"drops": report.to_dict()}
