"""Regression tests for the data-layer findings of "nothing lost, nothing silent".

Each test reproduces one hostile or careless input: non-finite values, outlier frames and
coordinates, misparsed layouts, rows lost without a count, empty results, unreadable files.
The cache findings (corrupt entries, source keys, stale parts, drops shown on a hit) are in
``test_cache.py``.
"""

from __future__ import annotations

import os

import h5py
import numpy as np
import pandas as pd
import pytest
import scipy.io
from rich.console import Console

from safecast.data import ApolloScapeDataModule, NGSIMDataModule
from safecast.data.apolloscape import apollo_window, build_apollo_samples, read_apolloscape
from safecast.data.cslstm_mat import HLTP, read_samples, write_mat
from safecast.data.dataset import make_sample
from safecast.data.errors import DataFormatError
from safecast.data.highd import highd_window, read_highd
from safecast.data.ngsim import read_ngsim
from safecast.data.samples import WindowConfig, build_samples
from safecast.data.stats import dataset_stats, print_stats
from tests.apollo_factory import moving
from tests.apollo_factory import write as write_apollo
from tests.highd_factory import cruise, write_recording
from tests.ngsim_factory import cruising, scene, write_csv, write_raw

W = WindowConfig()


def assert_finite(sset) -> None:
    """Every sample of ``sset``, as the model gets it, is finite."""
    assert len(sset) > 0
    for i in range(len(sset)):
        s = make_sample(sset, i, 0)
        for key in ("hist", "fut", "origin", "heading"):
            assert np.isfinite(s[key]).all(), (key, i)


def ngsim_sets(path, window=W):
    tracks, report = read_ngsim(path)
    return [build_samples(t, window) for t in tracks], report


def small_scene():
    return scene(n_vehicles=6, frames=120)


# --- finite data only -------------------------------------------------------------------


def test_ngsim_raw_inf_coordinate_is_dropped_and_counted(tmp_path):
    rows = small_scene()
    rows.loc[10, "Local_Y"] = np.inf
    sets, report = ngsim_sets(write_raw(tmp_path / "rec.txt", rows))
    assert report.dropped == {"NaN or inf in Local_Y": 1}
    assert_finite(sets[0])


def test_ngsim_csv_inf_speed_is_dropped_and_counted(tmp_path):
    rows = small_scene()
    rows.loc[0, "v_Vel"] = -np.inf
    sets, report = ngsim_sets(write_csv(tmp_path / "rec.csv", rows))
    assert report.dropped == {"NaN or inf in v_Vel": 1}
    assert_finite(sets[0])


def test_ngsim_ten_inf_rows_do_not_make_every_row_a_neighbour(tmp_path):
    rows = scene(n_vehicles=12, frames=200)
    clean = ngsim_sets(write_raw(tmp_path / "clean.txt", rows))[0][0]
    rows.loc[rows.index[::240][:10], "Local_Y"] = np.inf
    sset = ngsim_sets(write_raw(tmp_path / "inf.txt", rows))[0][0]
    assert np.diff(sset.nbr_ptr).max() <= np.diff(clean.nbr_ptr).max() <= 11
    assert_finite(sset)


def test_ngsim_huge_coordinate_is_an_error_naming_file_and_vehicle(tmp_path):
    rows = small_scene()
    rows.loc[rows.Vehicle_ID == 2, "Local_Y"] += 1e12
    tracks, _ = read_ngsim(write_raw(tmp_path / "rec.txt", rows))
    with pytest.raises(DataFormatError, match=r"rec\.txt: vehicle 2, frame 1: y = .* plausible"):
        build_samples(tracks[0], W)


def test_highd_inf_position_is_dropped_and_counted(tmp_path):
    rows = cruise(1, 2, 5, 10.0, 30.0)
    rows.loc[7, "x"] = np.inf
    tracks, report, rate = read_highd(write_recording(tmp_path, [rows]))
    assert report.dropped == {"NaN or inf in x": 1}
    assert_finite(build_samples(tracks[0], highd_window(rate)))


def test_apolloscape_inf_position_is_dropped_and_counted(tmp_path):
    rows = moving(1, 1, (0.0, 5.0), frames=range(30))
    rows.loc[20, "y"] = np.inf
    tracks, report = read_apolloscape(write_apollo(tmp_path / "rec.txt", rows))
    assert report.dropped == {"NaN or inf in y": 1}
    assert_finite(build_apollo_samples(tracks, apollo_window()))


def test_apolloscape_ten_inf_rows_do_not_make_every_row_a_neighbour(tmp_path):
    objects = [moving(k, 1, (0.0, 5.0), start=(100.0 + 50.0 * k, 50.0)) for k in range(1, 12)]
    rows = pd.concat(objects, ignore_index=True)
    rows.loc[rows.index[::20][:10], "x"] = -np.inf
    tracks, report = read_apolloscape(write_apollo(tmp_path / "rec.txt", rows))
    sset = build_apollo_samples(tracks, apollo_window())
    assert sum(report.dropped.values()) == 10 and len(sset.nbr) == 0
    assert_finite(sset)


def test_mat_inf_in_tracks_and_nan_in_traj_are_dropped_and_counted(tmp_path):
    tracks, _ = read_ngsim(write_raw(tmp_path / "rec.txt", small_scene()))
    sset = build_samples(tracks[0], W)
    path = tmp_path / "TrainSet.mat"
    write_mat(path, tracks, [sset], layout=HLTP)
    content = scipy.io.loadmat(path)
    content["traj"][3, 2] = np.nan
    content["tracks"][0, 0][1, 100] = np.inf
    scipy.io.savemat(path, {"traj": content["traj"], "tracks": content["tracks"]})
    sets, extra = read_samples(path, W)
    assert extra["drops"]["dropped"] == {"NaN or inf in traj frame": 1, "NaN or inf in tracks x": 1}
    assert len(sets[0]) == len(sset) - 1
    assert_finite(sets[0])


# --- bounded memory ---------------------------------------------------------------------


def test_ngsim_row_at_frame_1e9_is_an_error_naming_the_vehicle(tmp_path):
    rows = small_scene()
    outlier = rows.iloc[[0]].assign(Frame_ID=1_000_000_000)
    tracks, _ = read_ngsim(write_raw(tmp_path / "rec.txt", pd.concat([rows, outlier])))
    with pytest.raises(DataFormatError, match=r"rec\.txt: vehicle 1: track spans 1000000000"):
        build_samples(tracks[0], W)


def test_apolloscape_row_at_frame_1e9_is_an_error_naming_the_object(tmp_path):
    rows = moving(3, 1, (0.0, 5.0), frames=range(30))
    outlier = rows.iloc[[-1]].assign(frame_id=1_000_000_000)
    tracks, _ = read_apolloscape(write_apollo(tmp_path / "rec.txt", rows, outlier))
    with pytest.raises(DataFormatError, match=r"rec\.txt: vehicle 3: track spans"):
        build_apollo_samples(tracks, apollo_window())


def test_gap_inside_one_track_beyond_the_limit_is_an_error_and_configurable(tmp_path):
    rows = pd.concat([cruising(1, 1, 100, 12.0, 2), cruising(1, 800, 100, 12.0, 2, y0=900.0)])
    tracks, _ = read_ngsim(write_raw(tmp_path / "gap.txt", rows))
    with pytest.raises(DataFormatError, match=r"gap\.txt: vehicle 1: no row from frame 100 to 800"):
        build_samples(tracks[0], W)
    assert len(build_samples(tracks[0], WindowConfig(max_gap_s=120.0))) > 0


def test_track_longer_than_the_limit_is_an_error(tmp_path):
    tracks, _ = read_ngsim(write_raw(tmp_path / "long.txt", cruising(1, 1, 300, 12.0, 2)))
    with pytest.raises(DataFormatError, match=r"long\.txt: vehicle 1: track spans 300 frames"):
        build_samples(tracks[0], WindowConfig(max_track_s=20.0))


def test_sparse_tracks_beyond_the_fill_limit_are_an_error(tmp_path):
    rows = pd.concat([cruising(k, 1, 500, 12.0, 2).iloc[[0, -1]] for k in range(1, 301)])
    tracks, _ = read_ngsim(write_raw(tmp_path / "sparse.txt", rows))
    with pytest.raises(DataFormatError, match=r"sparse\.txt: tracks have 149400 missing frames"):
        build_samples(tracks[0], W)


# --- misparsing -------------------------------------------------------------------------


def test_ngsim_raw_19_fields_is_an_error(tmp_path):
    path = write_raw(tmp_path / "wide.txt", small_scene())
    path.write_text("".join(f"7 {line}\n" for line in path.read_text().splitlines()))
    with pytest.raises(DataFormatError, match=r"wide\.txt, line 1: expected 18 .* found 19"):
        read_ngsim(path)


def test_ngsim_csv_columns_differing_only_in_case_are_an_error(tmp_path):
    rows = small_scene()
    rows["local_y"] = rows["Local_Y"] + 100.0
    with pytest.raises(DataFormatError, match=r"columns 'Local_Y' and 'local_y' name the same"):
        read_ngsim(write_csv(tmp_path / "case.csv", rows))


def test_csv_trailing_comma_on_every_line_is_an_error_not_an_index(tmp_path):
    path = write_csv(tmp_path / "trail.csv", small_scene())
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0]] + [line + "," for line in lines[1:]]) + "\n")
    with pytest.raises(DataFormatError, match=r"trail\.csv, line 2: expected 20 comma-separated"):
        read_ngsim(path)


def test_highd_duplicate_column_is_an_error(tmp_path):
    path = write_recording(tmp_path, [cruise(1, 2, 5, 10.0, 30.0)])
    lines = path.read_text().splitlines()
    lines[0] = lines[0].replace("yVelocity", "x")
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFormatError, match=r"columns 'x' and 'x' name the same field"):
        read_highd(path)


# --- no silent loss ---------------------------------------------------------------------


def test_ngsim_csv_empty_location_is_counted(tmp_path):
    rows = small_scene().assign(Location="us-101")
    rows.loc[[3, 4], "Location"] = ""
    tracks, report = read_ngsim(write_csv(tmp_path / "loc.csv", rows))
    assert report.dropped == {"empty Location": 2}
    assert [t.name for t in tracks] == ["loc:us-101"] and len(tracks[0]) == len(rows) - 2


def test_mat_traj_rows_whose_frame_is_not_in_tracks_are_counted(tmp_path):
    tracks, _ = read_ngsim(write_raw(tmp_path / "rec.txt", small_scene()))
    sset = build_samples(tracks[0], W)
    path = tmp_path / "TestSet.mat"
    write_mat(path, tracks, [sset])
    content = scipy.io.loadmat(path)
    content["traj"][:5, 2] += 10_000
    scipy.io.savemat(path, {"traj": content["traj"], "tracks": content["tracks"]})
    sets, extra = read_samples(path, W)
    assert extra["drops"]["dropped"] == {"traj (vehId, frame) not in tracks": 5}
    assert len(sets[0]) == len(sset) - 5


def test_apolloscape_nan_in_unused_columns_keeps_the_row(tmp_path):
    rows = moving(1, 1, (0.0, 5.0))
    rows.loc[2, "heading"] = np.nan
    rows.loc[3, "z"] = np.nan
    rows.loc[4, ["length", "width", "height"]] = np.nan
    tracks, report = read_apolloscape(write_apollo(tmp_path / "rec.txt", rows))
    assert report.dropped == {} and len(tracks) == 20


def test_ngsim_csv_nan_global_time_is_counted_not_a_phantom_recording(tmp_path):
    rows = small_scene()
    rows.loc[7, "Global_Time"] = np.nan
    tracks, report = read_ngsim(write_csv(tmp_path / "t.csv", rows))
    assert [t.name for t in tracks] == ["t"]
    assert report.dropped == {"NaN or inf in Global_Time": 1}


def test_ngsim_csv_jumped_global_time_is_counted_not_a_phantom_recording(tmp_path):
    rows = small_scene()
    rows.loc[7, "Global_Time"] += 3_600_000
    tracks, report = read_ngsim(write_csv(tmp_path / "t.csv", rows))
    assert [t.name for t in tracks] == ["t"] and len(tracks[0]) == len(rows) - 1
    assert report.dropped == {"Global_Time matches no recording period (jumped clock?)": 1}


def test_ngsim_raw_file_is_one_recording_whatever_its_global_time(tmp_path):
    rows = small_scene()
    rows.loc[7, "Global_Time"] = np.nan
    rows.loc[8, "Global_Time"] += 3_600_000
    tracks, report = read_ngsim(write_raw(tmp_path / "raw.txt", rows))
    assert [t.name for t in tracks] == ["raw"] and report.dropped == {}


# --- empty results are errors ------------------------------------------------------------


def test_ngsim_csv_header_only_is_an_error(tmp_path):
    path = write_csv(tmp_path / "head.csv", small_scene().iloc[:0])
    with pytest.raises(DataFormatError, match=r"head\.csv: no data rows after the header"):
        read_ngsim(path)


def test_highd_header_only_tracks_file_is_an_error(tmp_path):
    path = write_recording(tmp_path, [cruise(1, 2, 5, 10.0, 30.0)])
    path.write_text(path.read_text().splitlines()[0] + "\n")
    with pytest.raises(DataFormatError, match=r"01_tracks\.csv: no data rows after the header"):
        read_highd(path)


def test_mat_empty_traj_is_an_error(tmp_path):
    tracks, _ = read_ngsim(write_raw(tmp_path / "rec.txt", small_scene()))
    path = tmp_path / "TestSet.mat"
    write_mat(path, tracks, [build_samples(tracks[0], W)])
    content = scipy.io.loadmat(path)
    scipy.io.savemat(path, {"traj": content["traj"][:0], "tracks": content["tracks"]})
    with pytest.raises(DataFormatError, match=r"TestSet\.mat: 'traj' must be a 2-D table with"):
        read_samples(path, W)


def test_file_with_every_row_dropped_is_an_error(tmp_path):
    rows = small_scene().assign(Local_X=np.nan)
    with pytest.raises(DataFormatError, match=r"nan\.txt: no usable rows: 720 of 720 row"):
        read_ngsim(write_raw(tmp_path / "nan.txt", rows))


def test_zero_sample_file_warns_why_and_data_stats_prints_it(tmp_path, caplog):
    write_raw(tmp_path / "short.txt", scene(n_vehicles=3, frames=20))
    dm = NGSIMDataModule(paths=[str(tmp_path / "short.txt")], cache_dir=str(tmp_path / "c"))
    with caplog.at_level("WARNING", logger="safecast.data"):
        stats = dataset_stats(dm)
    assert "recording short yields no samples: no vehicle is tracked for 3 s" in caplog.text
    assert stats["samples"] == {"train": 0, "val": 0, "test": 0}
    console = Console(record=True, width=200)
    print_stats(stats, console)
    assert "Plausibility" in console.export_text()


def test_data_stats_plausibility_table_shows_speeds_gaps_and_drops(tmp_path):
    rows = small_scene()
    rows.loc[5, "Local_Y"] = np.nan
    rows = rows.drop(index=[30, 31])
    write_raw(tmp_path / "rec.txt", rows)
    dm = NGSIMDataModule(paths=[str(tmp_path / "rec.txt")], cache_dir=str(tmp_path / "c"))
    file = dataset_stats(dm)["plausibility"]["rec.txt"]
    assert file["frame_gaps"] == 2 and file["drops"]["dropped"] == {"NaN or inf in Local_Y": 1}
    assert file["speed_m_s"]["max"] == pytest.approx(13.0, abs=0.01)
    console = Console(record=True, width=250)
    print_stats(dataset_stats(dm), console)
    text = console.export_text()
    assert "NaN or inf in Local_Y: 1" in text and "12.0/13.0/13.0" in text


# --- other reader findings --------------------------------------------------------------


def test_ngsim_csv_non_utf8_byte_is_a_format_error(tmp_path):
    path = write_csv(tmp_path / "bytes.csv", small_scene())
    data = bytearray(path.read_bytes())
    data[data.index(b"\n") + 3] = 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(DataFormatError, match=r"bytes\.csv, line 2: field Frame_ID"):
        read_ngsim(path)


def test_highd_non_utf8_byte_is_a_format_error(tmp_path):
    path = write_recording(tmp_path, [cruise(1, 2, 5, 10.0, 30.0)])
    data = bytearray(path.read_bytes())
    data[data.index(b"\n") + 1] = 0xFE
    path.write_bytes(bytes(data))
    with pytest.raises(DataFormatError, match=r"01_tracks\.csv, line 2: field frame"):
        read_highd(path)


MAT_HEADER = b"MATLAB 5.0 MAT-file".ljust(116) + bytes(8) + b"\x00\x01IM"


@pytest.mark.parametrize(
    "content", [b"MATLAB 5.0", MAT_HEADER + b"\x01\x02\x03\x04" * 10], ids=["short", "garbage"]
)
def test_mat_reader_failures_are_format_errors_naming_the_file(tmp_path, content):
    path = tmp_path / "TrainSet.mat"
    path.write_bytes(content)
    with pytest.raises(DataFormatError, match=r"TrainSet\.mat: not a readable MATLAB file"):
        read_samples(path, W)


def test_mat_v73_tracks_that_is_no_cell_array_is_a_format_error(tmp_path):
    path = tmp_path / "TrainSet.mat"
    with h5py.File(path, "w") as handle:
        handle["traj"] = np.zeros((47, 2))
        handle.create_group("tracks")
    with pytest.raises(DataFormatError, match=r"TrainSet\.mat: variable 'tracks' must be a cell"):
        read_samples(path, W)


def test_highd_negative_width_is_dropped_and_counted_not_a_moved_position(tmp_path):
    rows = cruise(1, 2, 5, 10.0, 30.0)
    rows.loc[9, "width"] = -4.5
    rows.loc[10, "height"] = 0.0
    tracks, report, _ = read_highd(write_recording(tmp_path, [rows]))
    assert report.dropped == {"width or height <= 0 (bounding box centre unknown)": 2}
    assert 10 not in tracks[0].frame and 11 not in tracks[0].frame


def test_highd_lane_off_its_carriageway_is_counted(tmp_path):
    frames = np.arange(1, 51)
    rows = cruise(1, 2, 5, 10.0, 30.0, n=50)
    rows.loc[frames == 20, "laneId"] = 3
    _, report, _ = read_highd(write_recording(tmp_path, [rows]))
    assert report.flagged == {"laneId no lane of direction 2: lane unknown (-1)": 1}


def test_ngsim_huge_lane_id_is_flagged_and_keeps_every_neighbour(tmp_path):
    rows = small_scene()
    clean = ngsim_sets(write_raw(tmp_path / "clean.txt", rows))[0][0]
    rows.loc[rows.Vehicle_ID == 6, "Lane_ID"] = 65_538  # lane 2 once wrapped into int16
    sets, report = ngsim_sets(write_raw(tmp_path / "lane.txt", rows))
    assert report.flagged == {"Lane_ID outside 0..99: lane unknown (-1)": 120}
    six = np.searchsorted(clean.dense.vehicle_id, 6)
    unknown = clean.target == six
    expected = [
        set() if unknown[i] else set(clean.neighbours(i)) - {six} for i in range(len(clean))
    ]
    assert [set(sets[0].neighbours(i)) for i in range(len(sets[0]))] == expected


@pytest.mark.parametrize("rate", ["nan", "inf", "-25", "1e300"])
def test_highd_implausible_frame_rate_is_an_error(tmp_path, rate):
    path = write_recording(tmp_path, [cruise(1, 2, 5, 10.0, 30.0)])
    meta = tmp_path / "01_recordingMeta.csv"
    lines = meta.read_text().splitlines()
    fields = lines[1].split(",")
    fields[1] = rate
    meta.write_text("\n".join([lines[0], ",".join(fields)]) + "\n")
    with pytest.raises(DataFormatError, match=r"01_recordingMeta\.csv: frameRate .* expected a"):
        read_highd(path)


def test_mat_file_that_crashes_scipy_is_an_error_naming_it(tmp_path) -> None:
    """One flipped bit in the first variable's tag makes ``scipy.io.loadmat`` segfault (scipy
    1.x) instead of raising: the reader must survive it and name the file."""
    rng = np.random.default_rng(0)
    cells = np.empty((1, 3), dtype=object)
    for k in range(3):
        cells[0, k] = rng.normal(size=(3, 50))
    path = tmp_path / "TrainSet.mat"
    scipy.io.savemat(path, {"traj": rng.normal(size=(40, 47)), "tracks": cells})
    data = bytearray(path.read_bytes())
    data[145] ^= 1 << 3
    path.write_bytes(bytes(data))
    with pytest.raises(DataFormatError, match=r"TrainSet\.mat"):
        read_samples(path, WindowConfig(), scale=1.0)


# --- what a data folder holds -------------------------------------------------------------


def _apollo_folder(folder):
    """A data folder with two small ApolloScape recordings (of other content: a copy would be
    read once)."""
    folder.mkdir()
    for k in (1, 2):
        write_apollo(folder / f"rec{k}.txt", moving(1, 1, (5.0 * k, 0.0)), moving(2, 3, (0.0, 1.0)))
    return folder


def test_a_recording_reached_twice_is_read_once_and_counted(tmp_path, caplog):
    folder = _apollo_folder(tmp_path / "d")
    once = ApolloScapeDataModule(paths=[str(folder)], cache_dir=str(tmp_path / "c"))
    twice = ApolloScapeDataModule(
        paths=[str(folder), f"{folder}/", str(folder / "rec1.txt")], cache_dir=str(tmp_path / "c")
    )
    with caplog.at_level("WARNING", logger="safecast.data"):
        assert twice.source_files() == once.source_files() == sorted(folder.iterdir())
        twice.setup()
    assert "3 path(s) reach a recording already listed; each recording is read once" in caplog.text
    once.setup()
    assert len(twice.sets) == 2
    assert {n: len(d) for n, d in twice.datasets.items()} == {
        n: len(d) for n, d in once.datasets.items()
    }


def test_entries_of_a_data_folder_that_are_no_regular_file_are_skipped_and_counted(
    tmp_path, caplog
):
    folder = _apollo_folder(tmp_path / "d")
    os.mkfifo(folder / "fifo.txt")  # opening it would block data-stats forever
    (folder / "x.txt").mkdir()
    (folder / "loop.txt").symlink_to("loop.txt")
    (folder / "broken.txt").symlink_to("nowhere.txt")
    (folder / "sub").mkdir()  # not named like a recording: not counted
    dm = ApolloScapeDataModule(paths=[str(folder)], cache_dir=str(tmp_path / "c"))
    with caplog.at_level("WARNING", logger="safecast.data"):
        assert dm.source_files() == [folder / "rec1.txt", folder / "rec2.txt"]
        dm.source_files()
    assert caplog.text.count("skipped 4 entry(ies) that are no regular file") == 1
    for kind in ("broken.txt is a broken symlink", "fifo.txt is a FIFO", "loop.txt is a symlink"):
        assert kind in caplog.text
    dm.setup()
    assert len(dm.sets) == 2


def test_an_explicit_path_that_is_no_regular_file_is_named(tmp_path):
    os.mkfifo(tmp_path / "fifo.txt")
    (tmp_path / "loop.txt").symlink_to("loop.txt")
    for name, kind in (("fifo.txt", "a FIFO"), ("loop.txt", "a symlink loop")):
        dm = ApolloScapeDataModule(paths=[str(tmp_path / name)])
        with pytest.raises(DataFormatError, match=f"{name}: {kind}, not a recording file"):
            dm.source_files()
