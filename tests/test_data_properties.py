"""Property tests over every reader: damaged versions of a small valid file of each format.

Damage: random truncation, bit flips, a column dropped or duplicated, NaN/±inf, huge or
fractional values in any cell, frame gaps of any size. Whatever the damage, a reader either
raises :class:`DataFormatError` or returns samples that are all finite, with every row either
in the tracks or counted in the drop report; a NaN/inf in a used column is a counted drop (or
an error), one in an unused column changes nothing. The undamaged file is always one example
and must parse; each test asserts that at least a tenth of its examples parsed (so a reader
that rejects everything fails) and prints the counts (shown by ``pytest -rA``). The number of
examples is the Hypothesis profile's (``tests/conftest.py``: 25 in ``make test``, 100 in
``make test-all``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.io
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from safecast.data.apolloscape import USED as APOLLO_USED
from safecast.data.apolloscape import apollo_window, build_apollo_samples, read_apolloscape
from safecast.data.cslstm_mat import (
    CSLSTM,
    HLTP,
    Layout,
    read_samples,
    track_rows,
    traj_columns,
    write_mat,
)
from safecast.data.dataset import make_sample
from safecast.data.errors import DataFormatError
from safecast.data.highd import TRACK_COLUMNS, highd_window, read_highd
from safecast.data.ngsim import RAW_COLUMNS, REQUIRED, read_ngsim
from safecast.data.samples import WindowConfig, build_samples
from tests.apollo_factory import moving
from tests.highd_factory import cruise, write_recording
from tests.ngsim_factory import scene, write_csv

PROPERTY = settings(
    deadline=None,
    database=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
W = WindowConfig()
MIN_EXAMPLES = 10
UNDAMAGED = {"damage": [], "byte_damage": []}
VALUES = st.sampled_from([np.nan, np.inf, -np.inf, 1e12, -1e12, 1e300, 2.0**40, -1.0, 0.0, 0.5])
FRACTION = st.floats(0.0, 1.0, exclude_max=True)
GAPS = st.sampled_from([1, 7, 80, 700, 10**6, 10**9])

CELL = st.tuples(st.just("cell"), FRACTION, FRACTION, VALUES)
COLUMN = st.tuples(st.sampled_from(["drop", "duplicate"]), FRACTION)
GAP = st.tuples(st.just("gap"), FRACTION, GAPS)
TABLE_DAMAGE = st.lists(st.one_of(CELL, CELL, COLUMN, GAP), max_size=3)
BYTE_DAMAGE = st.one_of(  # 3 in 4 files undamaged bytewise: most byte damage is an error
    st.just([]),
    st.just([]),
    st.just([]),
    st.lists(
        st.one_of(
            st.tuples(st.just("truncate"), FRACTION),
            st.tuples(st.just("flip"), FRACTION, FRACTION),
        ),
        min_size=1,
        max_size=2,
    ),
)


@pytest.fixture
def count_examples(record_property, request, caplog):
    """Counter for one property test; prints and records how many examples it ran.

    Drop warnings are silenced: hundreds of expected ones would bury the count.
    """
    caplog.set_level(logging.ERROR, logger="safecast.data")
    counter = {"examples": 0, "errors": 0}
    yield counter
    parsed = counter["examples"] - counter["errors"]
    record_property("hypothesis_examples", counter["examples"])
    print(
        f"{request.node.name}: {counter['examples']} hypothesis examples, {parsed} parsed "
        f"({counter['errors']} DataFormatError)"
    )
    assert counter["examples"] >= MIN_EXAMPLES, counter
    assert parsed >= max(2, counter["examples"] // 10), (
        f"only {parsed} of {counter['examples']} parsed"
    )


# --- damage -----------------------------------------------------------------------------


def damage_table(rows: pd.DataFrame, damage: list, vehicle: str, frame: str) -> pd.DataFrame:
    """Apply table-level damage (cells by row/column fraction, columns, frame gaps)."""
    rows = rows.copy()
    for kind, *args in damage:
        n_cols = rows.shape[1]
        if kind == "cell":
            rows.iloc[int(args[0] * len(rows)), int(args[1] * n_cols)] = args[2]
        elif kind == "drop":
            rows = rows.iloc[:, [k for k in range(n_cols) if k != int(args[0] * n_cols)]]
        elif kind == "duplicate":
            at = int(args[0] * n_cols)
            rows.insert(at + 1, rows.columns[at], rows.iloc[:, at], allow_duplicates=True)
        elif list(rows.columns).count(vehicle) == 1 and list(rows.columns).count(frame) == 1:
            at = int(args[0] * len(rows))
            later = (rows[vehicle] == rows[vehicle].iloc[at]) & (np.arange(len(rows)) >= at)
            rows.loc[later.to_numpy(), frame] += args[1]
    return rows


def damage_bytes(path: Path, damage: list) -> None:
    data = bytearray(path.read_bytes())
    for kind, *args in damage:
        if kind == "truncate":
            data = data[: int(args[0] * len(data))]
        elif data:
            data[int(args[0] * len(data))] ^= 1 << int(args[1] * 8)
    path.write_bytes(bytes(data))


def single_value(damage: list, byte_damage: list, columns: list[str]) -> tuple[str, float] | None:
    """(column, value) when the only damage is one cell, else None."""
    if len(damage) != 1 or byte_damage or damage[0][0] != "cell":
        return None
    _, _, col, value = damage[0]
    return columns[int(col * len(columns))], value


# --- checks -----------------------------------------------------------------------------


def assert_finite(sets) -> None:
    for k, sset in enumerate(sets):
        for i in range(len(sset)):
            s = make_sample(sset, i, k)
            for key in ("hist", "fut", "origin", "heading"):
                assert np.isfinite(s[key]).all(), (key, sset.dense.name, i)


def outcome(read: Callable[[], tuple], counter: dict, undamaged: bool) -> tuple | None:
    """The reader's result, or None for a DataFormatError (any other exception fails); the
    undamaged file must parse into samples."""
    counter["examples"] += 1
    try:
        result = read()
    except DataFormatError:
        if undamaged:
            raise
        counter["errors"] += 1
        return None
    if undamaged:
        assert sum(map(len, result[0])) > 0, "the undamaged file gave no samples"
    return result


def check_value_policy(report, single: tuple[str, float] | None, used: tuple[str, ...]) -> None:
    """A non-finite value in a used column is a counted drop; in an unused one, nothing."""
    if single is None or np.isfinite(single[1]):
        return
    column, _ = single
    if column in used:
        assert report.dropped == {f"NaN or inf in {column}": 1}, (column, report.dropped)
    else:
        assert report.dropped == {}, (column, report.dropped)


# --- NGSIM raw and CSV ------------------------------------------------------------------


NGSIM_ROWS = scene(n_vehicles=4, frames=90).astype(np.float64)


def write_table(path: Path, rows: pd.DataFrame) -> Path:
    np.savetxt(path, rows.to_numpy(np.float64), fmt="%.10g", delimiter=" ")
    return path


def read_ngsim_samples(path: Path) -> tuple:
    tracks, report = read_ngsim(path)
    sets = [build_samples(t, W) for t in tracks]
    assert report.kept_rows == sum(map(len, tracks))
    return sets, report


def test_ngsim_raw_reader_errs_or_gives_finite_counted_samples(tmp_path, count_examples):
    path = tmp_path / "rec.txt"

    @PROPERTY
    @example(**UNDAMAGED)
    @given(damage=TABLE_DAMAGE, byte_damage=BYTE_DAMAGE)
    def run(damage, byte_damage):
        write_table(path, damage_table(NGSIM_ROWS, damage, "Vehicle_ID", "Frame_ID"))
        damage_bytes(path, byte_damage)
        result = outcome(
            lambda: read_ngsim_samples(path), count_examples, not damage and not byte_damage
        )
        if result is not None:
            assert_finite(result[0])
            single = single_value(damage, byte_damage, list(RAW_COLUMNS))
            check_value_policy(result[1], single, REQUIRED)

    run()


def test_ngsim_csv_reader_errs_or_gives_finite_counted_samples(tmp_path, count_examples):
    path = tmp_path / "rec.csv"
    base = pd.read_csv(write_csv(tmp_path / "base.csv", NGSIM_ROWS)).astype(np.float64)

    @PROPERTY
    @example(**UNDAMAGED)
    @given(damage=TABLE_DAMAGE, byte_damage=BYTE_DAMAGE)
    def run(damage, byte_damage):
        damage_table(base, damage, "Vehicle_ID", "Frame_ID").to_csv(path, index=False)
        damage_bytes(path, byte_damage)
        result = outcome(
            lambda: read_ngsim_samples(path), count_examples, not damage and not byte_damage
        )
        if result is not None:
            assert_finite(result[0])
            single = single_value(damage, byte_damage, list(base.columns))
            check_value_policy(result[1], single, (*REQUIRED, "Global_Time"))

    run()


# --- highD ------------------------------------------------------------------------------


def test_highd_reader_errs_or_gives_finite_counted_samples(tmp_path, count_examples):
    path = write_recording(tmp_path, [cruise(1, 2, 5, 10.0, 30.0, n=260),
                                      cruise(2, 2, 6, 14.0, 28.0, n=260)])  # fmt: skip
    files = {name: (tmp_path / f"01_{name}.csv").read_bytes()
             for name in ("tracks", "tracksMeta", "recordingMeta")}  # fmt: skip
    base = pd.read_csv(path).astype(np.float64)

    def read() -> tuple:
        tracks, report, rate = read_highd(path)
        assert report.kept_rows == sum(map(len, tracks))
        return [build_samples(t, highd_window(rate)) for t in tracks], report

    @PROPERTY
    @example(**UNDAMAGED, target="tracks")
    @given(
        damage=TABLE_DAMAGE,
        byte_damage=BYTE_DAMAGE,
        target=st.sampled_from(["tracks", "tracks", "tracksMeta", "recordingMeta"]),
    )
    def run(damage, byte_damage, target):
        for name, data in files.items():
            (tmp_path / f"01_{name}.csv").write_bytes(data)
        damage_table(base, damage, "id", "frame").to_csv(path, index=False, float_format="%.10g")
        damage_bytes(tmp_path / f"01_{target}.csv", byte_damage)
        result = outcome(read, count_examples, not damage and not byte_damage)
        if result is not None:
            assert_finite(result[0])
            single = single_value(damage, byte_damage, list(base.columns))
            check_value_policy(result[1], single, TRACK_COLUMNS)

    run()


# --- ApolloScape ------------------------------------------------------------------------


APOLLO_ROWS = pd.concat(
    [
        moving(1, 1, (0.0, 5.0)),
        moving(2, 3, (1.0, 0.5), start=(95.0, 52.0)),
        moving(3, 2, (-4.0, 0.0), start=(120.0, 40.0)),
    ]
).astype(np.float64)


def test_apolloscape_reader_errs_or_gives_finite_counted_samples(tmp_path, count_examples):
    path = tmp_path / "rec.txt"

    def read() -> tuple:
        tracks, report = read_apolloscape(path)
        assert report.kept_rows == len(tracks)
        return [build_apollo_samples(tracks, apollo_window())], report

    @PROPERTY
    @example(**UNDAMAGED)
    @given(damage=TABLE_DAMAGE, byte_damage=BYTE_DAMAGE)
    def run(damage, byte_damage):
        rows = damage_table(APOLLO_ROWS, damage, "object_id", "frame_id")
        if list(rows.columns).count("frame_id") == 1:
            rows = rows.sort_values("frame_id", kind="stable")
        write_table(path, rows)
        damage_bytes(path, byte_damage)
        result = outcome(read, count_examples, not damage and not byte_damage)
        if result is not None:
            assert_finite(result[0])
            single = single_value(damage, byte_damage, list(APOLLO_ROWS.columns))
            check_value_policy(result[1], single, APOLLO_USED)

    run()


# --- CS-LSTM / HLTP (MoCAD) .mat --------------------------------------------------------


def mat_base(tmp_path: Path, layout: Layout) -> dict[str, np.ndarray]:
    path = write_table(tmp_path / "scene.txt", NGSIM_ROWS)
    tracks, _ = read_ngsim(path)
    write_mat(tmp_path / "base.mat", tracks, [build_samples(tracks[0], W)], layout=layout)
    content = scipy.io.loadmat(tmp_path / "base.mat")
    return {"traj": content["traj"], "tracks": content["tracks"]}


MAT_DAMAGE = st.lists(
    st.one_of(
        st.tuples(st.just("traj"), FRACTION, FRACTION, VALUES),
        st.tuples(st.just("track"), FRACTION, FRACTION, FRACTION, VALUES),
        st.tuples(st.just("drop"), FRACTION),
        st.tuples(st.just("gap"), FRACTION, FRACTION, GAPS),
    ),
    max_size=3,
)


def damage_mat(base: dict[str, np.ndarray], damage: list) -> dict[str, np.ndarray]:
    traj = base["traj"].copy()
    cells = base["tracks"].copy()
    for kind, *args in damage:
        if kind == "traj":
            traj[int(args[0] * traj.shape[0]), int(args[1] * traj.shape[1])] = args[2]
        elif kind == "drop":
            traj = np.delete(traj, int(args[0] * traj.shape[1]), axis=1)
        else:
            k = int(args[0] * cells.shape[1])
            cell = cells[0, k].copy()
            if kind == "track":
                cell[int(args[1] * cell.shape[0]), int(args[2] * cell.shape[1])] = args[3]
            else:
                cell[0, int(args[1] * cell.shape[1]) :] += args[2]
            cells[0, k] = cell
    return {"traj": traj, "tracks": cells}


@pytest.mark.parametrize("layout", [CSLSTM, HLTP], ids=["cslstm", "hltp-mocad"])
def test_mat_reader_errs_or_gives_finite_counted_samples(tmp_path, count_examples, layout):
    base = mat_base(tmp_path, layout)
    path = tmp_path / "TrainSet.mat"

    @PROPERTY
    @example(**UNDAMAGED)
    @given(damage=MAT_DAMAGE, byte_damage=BYTE_DAMAGE)
    def run(damage, byte_damage):
        content = damage_mat(base, damage)
        scipy.io.savemat(path, content)
        damage_bytes(path, byte_damage)
        result = outcome(
            lambda: read_samples(path, W, scale=1.0), count_examples, not damage and not byte_damage
        )
        if result is None:
            return
        sets, extra = result
        assert_finite(sets)
        dropped = extra["drops"]["dropped"]
        if not byte_damage:
            traj_drops = sum(n for reason, n in dropped.items() if "traj" in reason)
            assert sum(map(len, sets)) == content["traj"].shape[0] - traj_drops
        if len(damage) == 1 and not byte_damage:
            check_mat_value_policy(content, damage[0], layout, dropped)

    run()


def check_mat_value_policy(content: dict, damage: tuple, layout: Layout, dropped: dict) -> None:
    """One non-finite value: counted when its traj column or tracks row is used, else nothing."""
    kind, *args = damage
    if kind not in ("traj", "track") or np.isfinite(args[-1]):
        return
    if kind == "traj":
        name = traj_columns(layout).get(int(args[1] * content["traj"].shape[1]))
        expected = f"NaN or inf in traj {name}"
    else:
        name = track_rows(layout).get(int(args[1] * layout.track_rows))
        expected = f"NaN or inf in tracks {name}"
    if name is None:
        assert dropped == {}, dropped
    else:
        assert dropped.get(expected) == 1, (expected, dropped)
