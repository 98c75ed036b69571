"""CS-LSTM-format ``.mat`` files (``traj`` + ``tracks``), MATLAB v5 (scipy) and v7.3 (h5py).

Two published layouts, told apart by the number of rows of each ``tracks`` cell:

* CS-LSTM (nachiket92/conv-social-pooling): ``traj`` columns dsId, vehId, frame, x, y, lane,
  lat (1 keep, 2 left, 3 right), lon (1 normal, 2 brake), 39 grid cells (13 longitudinal × 3
  lanes, each the id of the vehicle in it or 0); ``tracks{ds, veh}`` = [frame; x; y].
* STDAN / HLTP (also MoCAD's loaders): ``traj`` columns dsId, vehId, frame, x, y, v, a, lane,
  class, lat, lon, 39 grid cells; ``tracks{ds, veh}`` = [frame; x; y; v; a; lane; class; lat; lon].

Samples are the file's ``traj`` rows and neighbours its grid ids, so a user's CS-LSTM split and
neighbour sets are kept. Lateral labels come from the file; longitudinal labels are recomputed
with the 3-class speed-ratio rule (CS-LSTM stores only normal/brake). Lengths are multiplied by
``scale`` (feet → metres by default).

Values used, and what happens to a bad one (see :mod:`safecast.data.checks`); the drop report
counts ``traj`` rows (samples) and ``tracks`` columns (one vehicle at one frame) together:

* ``traj`` dsId, vehId, frame, lateral maneuver, the 39 grid ids (and lane, CS-LSTM layout):
  NaN/inf → the row (sample) is dropped, counted; a non-integer or out-of-range id, a lateral
  code other than 1-3 and a grid id without a ``tracks`` entry → :class:`DataFormatError`
  naming the file, the row and the column. A row whose (vehId, frame) is not in ``tracks`` is
  dropped and counted. Its x, y (and v, a, class, lon) are not used.
* ``tracks`` frame, x, y (and v, a, lane, class, STDAN/HLTP layout): NaN/inf → that column of
  the cell is dropped, counted; a non-integer frame, lane or class → error. Lane ids outside
  0..99 become -1, counted as flagged.

An unreadable file (anything the MATLAB or HDF5 reader rejects, or crashes on), a missing
variable, an unknown layout, an empty ``traj`` and a file with no usable row left are errors
naming the file.
"""

from __future__ import annotations

import faulthandler
import multiprocessing
import re
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import scipy.io

from safecast.core.contract import AgentType
from safecast.core.ngsim_format import CLASS_TO_TYPE, FEET
from safecast.data.checks import finite_rows, integer_ids, plausible_lanes
from safecast.data.errors import DataFormatError, DropReport
from safecast.data.samples import SampleSet, WindowConfig, longitudinal_from_speed
from safecast.data.tracks import Tracks, densify

GRID_CELLS = 39
TRACK_ROWS_HLTP = ("frame", "x", "y", "v", "a", "lane", "class")
SPLIT_BY_NAME = {"train": 0, "val": 1, "test": 2}


@dataclass(frozen=True)
class Layout:
    """Column positions of one ``traj``/``tracks`` variant."""

    track_rows: int
    lane: int
    lat: int
    grid: int
    v_class: int | None = None


CSLSTM = Layout(track_rows=3, lane=5, lat=6, grid=8)
HLTP = Layout(track_rows=9, lane=7, lat=9, grid=11, v_class=8)


def load_mat(path: Path) -> tuple[np.ndarray, list[list[np.ndarray | None]]]:
    """``traj`` [R, C] and ``tracks[ds][veh]`` ([rows, T] arrays, None where empty)."""
    try:
        return _load_v73(path) if h5py.is_hdf5(path) else _load_v5(path)
    except DataFormatError:
        raise
    except Exception as err:  # scipy/h5py on untrusted bytes: any failure is the file's
        raise DataFormatError(
            path, f"not a readable MATLAB file: {type(err).__name__}: {err}"
        ) from None


def _loadmat_isolated(path: Path) -> dict[str, Any]:
    """``scipy.io.loadmat(path)`` in a forked child process. scipy's MATLAB-5 reader can crash
    the interpreter (SIGSEGV in its compiled code) on a damaged file instead of raising — one
    flipped bit in a variable's tag does it — so it runs where a crash is only a dead child,
    reported as an error naming the file (its fault handler is off: the crash is expected and
    reported, not a traceback to print). The arrays come back pickled."""
    context = multiprocessing.get_context("fork")
    try:
        with ProcessPoolExecutor(
            max_workers=1, mp_context=context, initializer=faulthandler.disable
        ) as pool:
            return pool.submit(scipy.io.loadmat, path).result()
    except BrokenProcessPool:
        raise DataFormatError(
            path, "damaged MATLAB-5 data: scipy.io.loadmat crashed reading it (re-export the file)"
        ) from None


def _load_v5(path: Path) -> tuple[np.ndarray, list[list[np.ndarray | None]]]:
    content = _loadmat_isolated(path)
    for key in ("traj", "tracks"):
        if key not in content:
            raise DataFormatError(path, f"missing variable {key!r}; found {sorted(content)}")
    cells = content["tracks"]
    if cells.dtype != object or cells.ndim != 2:
        raise DataFormatError(path, "variable 'tracks' must be a 2-D cell array {dsId, vehId}")
    tracks = [[_cell(c) for c in row] for row in cells]
    return np.asarray(content["traj"], np.float64), tracks


def _cell(value: np.ndarray) -> np.ndarray | None:
    return None if value.size == 0 else np.asarray(value, np.float64)


def _load_v73(path: Path) -> tuple[np.ndarray, list[list[np.ndarray | None]]]:
    with h5py.File(path, "r") as handle:
        for key in ("traj", "tracks"):
            if key not in handle:
                raise DataFormatError(path, f"missing variable {key!r}; found {sorted(handle)}")
        traj = np.asarray(handle["traj"], np.float64).T
        refs = handle["tracks"]
        if not isinstance(refs, h5py.Dataset) or refs.dtype != h5py.ref_dtype:
            raise DataFormatError(path, "variable 'tracks' must be a cell array (HDF5 references)")
        refs = np.asarray(refs).T
        tracks = [[_cell(np.asarray(handle[r]).T) for r in row] for row in refs]
    return traj, tracks


def _layout(path: Path, traj: np.ndarray, tracks: list[list[np.ndarray | None]]) -> Layout:
    if traj.ndim != 2 or traj.shape[0] == 0:
        raise DataFormatError(path, f"'traj' must be a 2-D table with rows, has shape {traj.shape}")
    if any(c.ndim != 2 for row in tracks for c in row if c is not None):
        raise DataFormatError(path, "every non-empty 'tracks' cell must be a 2-D array")
    rows = {c.shape[0] for row in tracks for c in row if c is not None}
    for layout in (CSLSTM, HLTP):
        if rows == {layout.track_rows} and traj.shape[1] == layout.grid + GRID_CELLS:
            return layout
    raise DataFormatError(
        path,
        f"unknown layout: tracks cells have {sorted(rows)} rows and traj {traj.shape[1]} columns; "
        f"expected 3 rows/{CSLSTM.grid + GRID_CELLS} columns (CS-LSTM) or "
        f"9 rows/{HLTP.grid + GRID_CELLS} columns (STDAN/HLTP)",
    )


def read_samples(
    path: Path, window: WindowConfig, scale: float = FEET, rate_hz: float = 10.0
) -> tuple[list[SampleSet], dict[str, object]]:
    """Sample sets (one per dsId) from a CS-LSTM/HLTP ``.mat`` file."""
    path = Path(path)
    traj, tracks = load_mat(path)
    layout = _layout(path, traj, tracks)
    n_track_rows = sum(c.shape[1] for row in tracks for c in row if c is not None)
    report = DropReport(source=str(path), total_rows=traj.shape[0] + n_track_rows)
    traj = _usable_traj(path, traj, layout, report)
    sets = []
    for ds in np.unique(traj[:, 0]).astype(int):
        rows = traj[traj[:, 0] == ds]
        if ds < 1 or ds > len(tracks):
            raise DataFormatError(path, f"traj dsId {ds} has no tracks column")
        cells = tracks[ds - 1]
        sets.append(_dataset(path, ds, rows, cells, layout, window, scale, rate_hz, report))
    report.require_rows(sum(map(len, sets)))
    split = next((v for k, v in SPLIT_BY_NAME.items() if re.match(k, path.stem, re.I)), None)
    extra: dict[str, object] = {"drops": report.to_dict()}
    return sets, extra if split is None else {**extra, "split": split}


def traj_columns(layout: Layout) -> dict[int, str]:
    """Used ``traj`` columns (index → name)."""
    used = {0: "dsId", 1: "vehId", 2: "frame", layout.lat: "lateral maneuver"}
    if layout.v_class is None:
        used[layout.lane] = "lane"
    return used | {layout.grid + k: f"grid cell {k + 1}" for k in range(GRID_CELLS)}


def _usable_traj(path: Path, traj: np.ndarray, layout: Layout, report: DropReport) -> np.ndarray:
    """``traj`` rows with every used value finite and integer (module docstring)."""
    used = traj_columns(layout)
    columns = list(used)
    keep = finite_rows(traj[:, columns], [f"traj {n}" for n in used.values()], report)
    traj = traj[keep]
    rows = np.nonzero(keep)[0]

    def error(what: str, row: int) -> DataFormatError:
        return DataFormatError(path, f"traj row {row + 1}: {what}")

    for column, name in used.items():
        integer_ids(traj[:, column], f"{name} (column {column + 1})", error, rows)
    bad = ~np.isin(traj[:, layout.lat], (1, 2, 3))
    if bad.any():
        row = int(np.argmax(bad))
        raise error(
            f"column {layout.lat + 1} (lateral maneuver): expected 1, 2 or 3, "
            f"found {traj[row, layout.lat]:g}", int(rows[row]),
        )  # fmt: skip
    return traj


def track_rows(layout: Layout) -> dict[int, str]:
    """Used rows of a ``tracks`` cell (index → name)."""
    names = ("frame", "x", "y") if layout.v_class is None else TRACK_ROWS_HLTP
    return dict(enumerate(names))


def _dataset(
    path: Path,
    ds: int,
    rows: np.ndarray,
    cells: list[np.ndarray | None],
    layout: Layout,
    window: WindowConfig,
    scale: float,
    rate_hz: float,
    report: DropReport,
) -> SampleSet:
    ids = [k + 1 for k, c in enumerate(cells) if c is not None]
    blocks = [cells[k - 1] for k in ids]
    counts = [b.shape[1] for b in blocks]
    stacked = np.concatenate(blocks, axis=1) if blocks else np.zeros((layout.track_rows, 0))
    vehicle = np.repeat(np.asarray(ids, np.int64), counts)
    used = track_rows(layout)
    keep = finite_rows(stacked[list(used)].T, [f"tracks {n}" for n in used.values()], report)
    stacked, vehicle = stacked[:, keep], vehicle[keep]

    def error(what: str, column: int) -> DataFormatError:
        return DataFormatError(path, f"tracks{{{ds}, {vehicle[column]}}}: {what}")

    index = np.arange(vehicle.size)
    frame = integer_ids(stacked[0], "frame", error, index)
    if layout.v_class is None:
        lane = _lane_from_traj(rows, vehicle, frame, layout)
        agent_type = np.full(vehicle.size, int(AgentType.OTHER))
        speed = accel = None
    else:
        lane = integer_ids(stacked[5], "lane", error, index)
        v_class = integer_ids(stacked[6], "class", error, index)
        agent_type = np.full(vehicle.size, int(AgentType.OTHER))
        for code, kind in CLASS_TO_TYPE.items():
            agent_type[v_class == code] = int(kind)
        speed, accel = stacked[3] * scale, stacked[4] * scale
    try:
        tracks = Tracks(
            name=f"{path.stem}:ds{ds}", rate_hz=rate_hz, vehicle=vehicle, frame=frame,
            x=stacked[1] * scale, y=stacked[2] * scale,
            lane=plausible_lanes(lane, "lane", report), agent_type=agent_type,
            speed=speed, accel=accel, source=str(path),
        )  # fmt: skip
    except ValueError as err:
        raise DataFormatError(path, str(err)) from None
    dense = densify(tracks, diff_frames=window.step, limits=window.limits)

    target = _vehicle_index(path, dense.vehicle_id, rows[:, 1].astype(np.int64), "vehId")
    t = rows[:, 2].astype(np.int64)
    present = dense.rows(target, t)[1]
    report.drop("traj (vehId, frame) not in tracks", int((~present).sum()))
    target, t, rows = target[present], t[present], rows[present]
    grid = rows[:, layout.grid :].astype(np.int64)
    owner, cell = np.nonzero(grid)
    nbr = _vehicle_index(path, dense.vehicle_id, grid[owner, cell], "grid vehicle id")
    ptr = np.concatenate(([0], np.cumsum(np.bincount(owner, minlength=len(rows)))))
    return SampleSet(
        dense=dense,
        config=window,
        target=target,
        frame=t,
        lat=rows[:, layout.lat].astype(np.int64) - 1,
        lon=longitudinal_from_speed(dense, target, t, window),
        nbr_ptr=ptr.astype(np.int64),
        nbr=nbr.astype(np.int32),
    )


def _vehicle_index(path: Path, known: np.ndarray, ids: np.ndarray, what: str) -> np.ndarray:
    index = np.searchsorted(known, ids)
    index = np.clip(index, 0, max(known.size - 1, 0))
    missing = known[index] != ids if known.size else np.ones(ids.size, bool)
    if missing.any():
        raise DataFormatError(path, f"{what} {ids[missing][0]} has no entry in 'tracks'")
    return index


def _lane_from_traj(
    rows: np.ndarray, vehicle: np.ndarray, frame: np.ndarray, layout: Layout
) -> np.ndarray:
    """3-row tracks carry no lane: take it from traj rows of the same (vehicle, frame)."""
    lane = np.full(vehicle.size, -1, np.int64)
    if vehicle.size == 0:
        return lane
    f0 = int(min(frame.min(), rows[:, 2].min()))
    span = int(max(frame.max(), rows[:, 2].max())) - f0 + 1
    key = vehicle.astype(np.int64) * span + (frame - f0)
    row_key = rows[:, 1].astype(np.int64) * span + (rows[:, 2].astype(np.int64) - f0)
    order = np.argsort(key)
    pos = np.clip(np.searchsorted(key[order], row_key), 0, key.size - 1)
    hit = key[order][pos] == row_key
    lane[order[pos[hit]]] = rows[hit, layout.lane].astype(np.int64)
    return lane


TYPE_TO_CLASS = {int(kind): code for code, kind in CLASS_TO_TYPE.items()}


def write_mat(
    path: Path,
    tracks: list[Tracks],
    sets: list[SampleSet],
    layout: Layout = CSLSTM,
    v73: bool = False,
    scale: float = FEET,
) -> None:
    """Export sample sets in a CS-LSTM/HLTP ``.mat`` layout (for baselines that read it).

    ``tracks[k]`` is the source of ``sets[k]`` (dsId k+1). Grid cells are 15 ft × lane,
    13 longitudinal cells per lane (left, own, right), as CS-LSTM.
    """
    traj_rows, cells = [], []
    for ds, (source, sset) in enumerate(zip(tracks, sets, strict=True), start=1):
        traj_rows.append(_traj_rows(ds, sset, layout, scale))
        cells.append(_track_cells(source, layout, scale))
    width = max(len(c) for c in cells)
    cell_array = np.empty((len(cells), width), dtype=object)
    cell_array.fill(np.zeros((0, 0)))
    for ds, row in enumerate(cells):
        for k, value in enumerate(row):
            cell_array[ds, k] = value
    traj = np.concatenate(traj_rows)
    if not v73:
        scipy.io.savemat(path, {"traj": traj, "tracks": cell_array})
        return
    with h5py.File(path, "w") as handle:
        handle["traj"] = traj.T
        refs = handle.create_group("#refs#")
        ref_array = np.empty(cell_array.T.shape, dtype=h5py.ref_dtype)
        for (k, ds), value in np.ndenumerate(cell_array.T):
            ref_array[k, ds] = refs.create_dataset(f"c{ds}_{k}", data=np.asarray(value).T).ref
        handle.create_dataset("tracks", data=ref_array, dtype=h5py.ref_dtype)


def _track_cells(source: Tracks, layout: Layout, scale: float) -> list[np.ndarray]:
    ids, start, counts = np.unique(source.vehicle, return_index=True, return_counts=True)
    cells = [np.zeros((0, 0))] * int(ids.max())
    for vid, s, n in zip(ids, start, counts, strict=True):
        part = slice(s, s + n)
        rows = [source.frame[part], source.x[part] / scale, source.y[part] / scale]
        if layout.v_class is not None:
            v_class = [TYPE_TO_CLASS.get(int(t), 0) for t in source.agent_type[part]]
            rows += [source.speed[part] / scale, source.accel[part] / scale,
                     source.lane[part], v_class, np.zeros(n), np.zeros(n)]  # fmt: skip
        cells[vid - 1] = np.asarray(rows, np.float64)
    return cells


def _traj_rows(ds: int, sset: SampleSet, layout: Layout, scale: float) -> np.ndarray:
    dense = sset.dense
    rows, _ = dense.rows(sset.target, sset.frame)
    out = np.zeros((len(sset), layout.grid + GRID_CELLS))
    out[:, 0] = ds
    out[:, 1] = dense.vehicle_id[sset.target]
    out[:, 2] = sset.frame
    out[:, 3:5] = dense.pos[rows] / scale
    out[:, layout.lane] = dense.lane[rows]
    out[:, layout.lat] = sset.lat + 1
    if layout.v_class is not None:
        out[:, 5] = dense.kin[rows, 3] / scale
        out[:, 6] = dense.kin[rows, 5] / scale
        out[:, 8] = [TYPE_TO_CLASS.get(int(t), 0) for t in dense.vehicle_type[sset.target]]
        out[:, 10] = sset.lon + 1
    else:
        out[:, 7] = np.where(sset.lon == 2, 2, 1)
    owner = np.repeat(np.arange(len(sset)), np.diff(sset.nbr_ptr))
    n_rows, _ = dense.rows(sset.nbr, sset.frame[owner])
    lane_col = dense.lane[n_rows].astype(int) - dense.lane[rows][owner] + 1
    lon_cell = np.rint((dense.pos[n_rows, 1] - dense.pos[rows][owner, 1]) / scale / 15.0) + 6
    out[owner, layout.grid + lane_col * 13 + lon_cell.astype(int)] = dense.vehicle_id[sset.nbr]
    return out
