"""The SUMO default dataset: NGSIM raw format, units, lane changes, determinism, caching."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from safecast.sim import CONGESTED, FREE_FLOW, scenario_dir, simulate
from safecast.sim.ngsim_writer import Recording, to_frame

pytestmark = pytest.mark.slow

SHORT = dataclasses.replace(CONGESTED, warmup_s=60.0, duration_s=60.0, seeds=(1, 2))


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Seeds 1 and 2 in one cache folder, seed 1 again in another."""
    a = simulate(SHORT, out_dir=tmp_path_factory.mktemp("a"), progress=False)
    b = simulate(
        dataclasses.replace(SHORT, seeds=(1,)), out_dir=tmp_path_factory.mktemp("b"), progress=False
    )
    return {"seed1": a[0], "seed2": a[1], "seed1_again": b[0]}


@pytest.fixture(scope="module")
def table(files: dict[str, Path]) -> np.ndarray:
    return np.loadtxt(files["seed1"])


def test_ngsim_layout_and_units(table: np.ndarray) -> None:
    assert table.ndim == 2 and table.shape[1] == 18 and len(table) > 1000
    ints = table[:, [0, 1, 2, 3, 10, 13, 14, 15]]
    assert np.array_equal(ints, np.round(ints))
    vid, frame = table[:, 0], table[:, 1]
    assert np.all((np.diff(vid) > 0) | ((np.diff(vid) == 0) & (np.diff(frame) == 1)))
    assert frame.min() == 1 and frame.max() == 600
    _, counts = np.unique(vid, return_counts=True)
    assert np.array_equal(np.repeat(counts, counts), table[:, 2])
    step = np.diff(frame) == 1
    assert np.all(np.diff(table[:, 3])[step] == 100)
    speed = table[:, 11]
    assert speed.min() >= 0 and speed.max() < 150
    assert table[:, 5].min() >= 0 and table[:, 5].max() <= 600 / 0.3048 + 1
    assert table[:, 13].min() >= 1 and table[:, 13].max() <= CONGESTED.lanes + 1
    assert set(np.unique(table[:, 10])) <= {2, 3}


def test_neighbours_are_same_lane_vehicles(table: np.ndarray) -> None:
    key = {(int(r[0]), int(r[1])): r for r in table}
    checked = 0
    for row in table[table[:, 14] > 0][:500]:
        ahead = key[(int(row[14]), int(row[1]))]
        assert ahead[13] == row[13] and ahead[5] > row[5]
        assert row[16] == pytest.approx(ahead[5] - row[5], abs=0.02)
        checked += 1
    assert checked > 0


def test_lane_changes_are_continuous(table: np.ndarray) -> None:
    vid, lane, x = table[:, 0], table[:, 13], table[:, 4]
    same = vid[1:] == vid[:-1]
    dx = np.where(same, np.abs(np.diff(x)), 0.0)
    changes = np.flatnonzero(same & (lane[1:] != lane[:-1]))
    assert len(changes) >= 1
    assert dx.max() <= 2.0
    moving_frames = [np.count_nonzero(dx[max(i - 20, 0) : i + 20] > 0.1) for i in changes]
    assert max(moving_frames) >= 20


def test_deterministic_per_seed(files: dict[str, Path]) -> None:
    assert files["seed1"].read_bytes() == files["seed1_again"].read_bytes()
    assert files["seed1"].read_bytes() != files["seed2"].read_bytes()


def test_cache_reused_and_keyed_by_settings(files: dict[str, Path]) -> None:
    folder = files["seed1"].parent
    stamp = files["seed1"].stat().st_mtime_ns
    again = simulate(dataclasses.replace(SHORT, seeds=(1,)), out_dir=folder.parent, progress=False)
    assert again == [files["seed1"]] and files["seed1"].stat().st_mtime_ns == stamp
    assert (folder / "settings.json").exists()
    assert not list(folder.glob("*.tmp"))
    assert scenario_dir(dataclasses.replace(SHORT, demand_main=6000.0)) != scenario_dir(SHORT)
    assert scenario_dir(dataclasses.replace(SHORT, seeds=(7,))) == scenario_dir(SHORT)
    assert scenario_dir(FREE_FLOW).name.startswith("free_flow-")


def test_writer_neighbours_and_headways() -> None:
    ones = np.ones(4)
    rec = Recording(
        vehicle=np.array([3, 1, 2, 4]),
        frame=np.ones(4, dtype=np.int64),
        local_x=np.array([1.8, 1.8, 5.5, 5.5]),
        local_y=np.array([10.0, 40.0, 20.0, 5.0]),
        global_x=ones,
        global_y=ones,
        length=4.8 * ones,
        width=1.8 * ones,
        v_class=np.array([2, 2, 3, 2]),
        speed=np.array([10.0, 0.0, 5.0, 0.0]),
        accel=np.zeros(4),
        lane=np.array([1, 1, 2, 2]),
    )
    t = to_frame(rec, time_origin_ms=0).set_index("Vehicle_ID")
    assert list(t.index) == [1, 2, 3, 4]
    assert t.loc[3, "Preceding"] == 1 and t.loc[1, "Following"] == 3 and t.loc[2, "Following"] == 4
    assert t.loc[3, "Space_Headway"] == pytest.approx(30.0 / 0.3048, abs=0.01)
    assert t.loc[3, "Time_Headway"] == pytest.approx(3.0, abs=0.01)
    assert t.loc[4, "Time_Headway"] == 9999.99
    assert t.loc[1, "Preceding"] == 0 and t.loc[1, "Space_Headway"] == 0.0
    assert t.loc[1, "Time_Headway"] == 0.0


def test_recording_parses_back_through_the_ngsim_reader(files: dict[str, Path]) -> None:
    from safecast.data.ngsim import read_ngsim
    from safecast.data.samples import WindowConfig, build_samples

    tracks, report = read_ngsim(files["seed1"])
    assert len(tracks) == 1 and report.dropped == {}
    t = tracks[0]
    same = np.diff(t.vehicle) == 0
    assert ((np.diff(t.lane) != 0) & same).sum() > 0, "no lane change in the recording"
    assert t.y.max() <= 600.0 + 1.0 and t.x.max() < 4 * 3.7
    sset = build_samples(t, WindowConfig(hist_len=6, fut_len=5, lat_window=20))
    assert len(sset) > 100
    assert (np.diff(sset.nbr_ptr) > 0).mean() > 0.5


def test_the_calibrated_default_varies_per_recording_and_wanders(tmp_path: Path) -> None:
    from safecast.sim import US101

    short = dataclasses.replace(US101, warmup_s=60.0, duration_s=60.0, seeds=(1, 2))
    one, two = (np.loadtxt(p) for p in simulate(short, out_dir=tmp_path, progress=False))
    assert len(one) > 1000 and len(two) > 1000
    routes = [(tmp_path / next(tmp_path.iterdir()).name / "sumo" / f"seed{k}" / "freeway.rou.xml")
              for k in (1, 2)]  # fmt: skip
    assert routes[0].read_text() != routes[1].read_text(), "both recordings drew one demand"
    keep_lane = (one[1:, 0] == one[:-1, 0]) & (one[1:, 13] == one[:-1, 13])
    sideways = np.abs(np.diff(one[:, 4]))[keep_lane] * 0.3048 * 10
    assert np.median(sideways) > 0.05, "no lateral wander inside a lane"
