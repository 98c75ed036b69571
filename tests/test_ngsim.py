"""NGSIM reader, windows, maneuvers, neighbours, splits, .mat round trips and bad input."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import scipy.io

from safecast.core.contract import LatManeuver, LonManeuver, collate
from safecast.data.cslstm_mat import CSLSTM, HLTP, read_samples, write_mat
from safecast.data.dataset import make_sample
from safecast.data.errors import DataFormatError
from safecast.data.ngsim import FEET, read_ngsim
from safecast.data.samples import WindowConfig, assign_split, build_samples
from tests.ngsim_factory import cruising, scene, vehicle, write_csv, write_raw

W = WindowConfig()


def one_set(path):
    tracks, _ = read_ngsim(path)
    assert len(tracks) == 1
    return tracks[0], build_samples(tracks[0], W)


def sample_at(sset, vid, frame):
    veh = int(np.searchsorted(sset.dense.vehicle_id, vid))
    hit = np.nonzero((sset.target == veh) & (sset.frame == frame))[0]
    assert hit.size == 1, f"no sample for vehicle {vid} at frame {frame}"
    return int(hit[0])


def test_raw_and_csv_agree_and_convert_feet(tmp_path):
    rows = scene()
    raw, _ = read_ngsim(write_raw(tmp_path / "trajectories-0750am-0805am.txt", rows))
    csv, _ = read_ngsim(write_csv(tmp_path / "export.csv", rows))
    a, b = raw[0], csv[0]
    for name in ("vehicle", "frame", "lane", "agent_type"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_allclose(a.y, b.y, atol=1e-6)
    first = rows.sort_values(["Vehicle_ID", "Frame_ID"]).iloc[0]
    assert a.y[0] == pytest.approx(first["Local_Y"] * 0.3048, abs=1e-6)
    assert a.x[0] == pytest.approx(first["Local_X"] * 0.3048, abs=1e-6)
    np.testing.assert_allclose(a.veh_length, b.veh_length)
    assert a.veh_length[0] == pytest.approx(first["v_Length"] * FEET)
    assert a.veh_width[0] == pytest.approx(first["v_Width"] * FEET)


def test_vehicle_sizes_reach_the_batch(tmp_path):
    """Per vehicle, the median box size over its track (m; 0 unknown) travels as the sample's
    ``agent_size`` (with the box centre half a length behind NGSIM's front-centre position),
    padded with 0 in the batch."""
    rows = scene()
    rows.loc[rows["Vehicle_ID"] == rows["Vehicle_ID"].iloc[0], "v_Length"] = 20.0
    _, sset = one_set(write_raw(tmp_path / "trajectories-0750am-0805am.txt", rows))
    lengths = sset.dense.vehicle_size[:, 0]
    assert lengths[0] == pytest.approx(20.0 * FEET) and lengths[1] == pytest.approx(15.0 * FEET)
    sample = make_sample(sset, 0, 0)
    agents = np.concatenate(([sset.target[0]], sset.neighbours(0)))
    np.testing.assert_allclose(sample["agent_size"], sset.dense.vehicle_size[agents])
    batch = collate([sample, make_sample(sset, 1, 0)])
    assert batch["agent_size"].shape == (*batch["agent_type"].shape, 3)
    np.testing.assert_allclose(sset.dense.vehicle_size[:, 2], lengths / 2)  # front-centre positions
    assert (batch["agent_size"][batch["agent_type"] == 0] == 0).all()


def test_csv_location_column_gives_one_recording_each(tmp_path):
    rows = pd.concat([scene().assign(Location="us-101"), scene(seed=1).assign(Location="i-80")])
    tracks, _ = read_ngsim(write_csv(tmp_path / "all.csv", rows))
    assert sorted(t.name for t in tracks) == ["all:i-80", "all:us-101"]


def test_windows_follow_frame_numbers_when_frames_are_missing(tmp_path):
    target = cruising(1, 1, 200, 12.0, 2)
    target = target[target.Frame_ID != 96]
    _, sset = one_set(write_raw(tmp_path / "gap.txt", target))
    s = make_sample(sset, sample_at(sset, 1, 100), 0)
    hist_frames = 100 + 2 * np.arange(-15, 1)
    assert not s["hist_mask"][list(hist_frames).index(96), 0]
    assert s["hist_mask"][:, 0].sum() == 15
    expected_y = 12.0 * (hist_frames - 100) / 10.0
    ok = s["hist_mask"][:, 0]
    np.testing.assert_allclose(s["hist"][ok, 0, 1], expected_y[ok], atol=1e-4)
    np.testing.assert_allclose(s["fut"][:, 1], 12.0 * 0.2 * np.arange(1, 26), atol=1e-4)
    assert s["fut_mask"].all()


def test_lane_change_left_is_left_inside_the_window_and_keep_outside(tmp_path):
    frames = np.arange(1, 201)
    lane = np.where(frames >= 101, 1, 2)
    rows = vehicle(1, frames, 12.0 * frames / 10.0, lane)
    _, sset = one_set(write_raw(tmp_path / "lc.txt", rows))
    lat = dict(zip(sset.frame.tolist(), sset.lat.tolist(), strict=True))
    assert min(lat) == 31 and max(lat) == 150
    for t, label in lat.items():
        inside = 61 <= t <= 140
        assert label == (LatManeuver.LEFT if inside else LatManeuver.KEEP), t


def test_lane_change_right(tmp_path):
    frames = np.arange(1, 201)
    rows = vehicle(1, frames, 12.0 * frames / 10.0, np.where(frames >= 101, 3, 2))
    _, sset = one_set(write_raw(tmp_path / "lc.txt", rows))
    assert sset.lat[sset.frame == 100][0] == LatManeuver.RIGHT
    assert sset.lat[sset.frame == 40][0] == LatManeuver.KEEP


@pytest.mark.parametrize(
    ("speed", "label"),
    [
        (lambda t: 4.0 + 1.0 * t, LonManeuver.ACCELERATE),
        (lambda t: 30.0 - 1.5 * t, LonManeuver.DECELERATE),
        (lambda t: 14.0 + 0 * t, LonManeuver.CONSTANT),
    ],
)
def test_longitudinal_labels(tmp_path, speed, label):
    frames = np.arange(1, 161)
    y = np.cumsum(speed(frames / 10.0) / 10.0)
    _, sset = one_set(write_raw(tmp_path / "lon.txt", vehicle(1, frames, y, 2)))
    assert sset.lon[sset.frame == 80][0] == label


def test_neighbour_entering_mid_window_is_masked_before_it_appears(tmp_path):
    target = cruising(1, 1, 200, 12.0, 2)
    entering = cruising(2, 91, 110, 12.0, 1, y0=12.0 * 9.0 + 5.0)
    far = cruising(3, 1, 200, 12.0, 2, y0=40.0)
    two_lanes_away = cruising(4, 1, 200, 12.0, 4, y0=1.0)
    rows = pd.concat([target, entering, far, two_lanes_away])
    _, sset = one_set(write_raw(tmp_path / "nbr.txt", rows))
    i = sample_at(sset, 1, 100)
    assert sset.dense.vehicle_id[sset.neighbours(i)].tolist() == [2]
    s = make_sample(sset, i, 0)
    assert s["hist"].shape == (16, 2, 6)
    np.testing.assert_array_equal(s["hist_mask"][:, 1], np.arange(16) >= 11)
    assert s["hist"][-1, 1, 1] == pytest.approx(5.0, abs=1e-3)
    lane_x = 12 * FEET
    assert s["hist"][-1, 1, 0] == pytest.approx(-lane_x, abs=1e-4)
    assert (s["hist"][~s["hist_mask"]] == 0).all()
    assert (s["lane"][~s["hist_mask"]] == -1).all()


def test_neighbour_range_is_90_feet(tmp_path):
    rows = pd.concat(
        [cruising(1, 1, 120, 12.0, 2), cruising(2, 1, 120, 12.0, 2, y0=27.0),
         cruising(3, 1, 120, 12.0, 3, y0=-28.0)]
    )  # fmt: skip
    _, sset = one_set(write_raw(tmp_path / "range.txt", rows))
    i = sample_at(sset, 1, 60)
    assert sset.dense.vehicle_id[sset.neighbours(i)].tolist() == [2]


def test_split_is_disjoint_deterministic_and_70_10_20():
    ids = np.arange(1, 1001)
    a = assign_split(ids, seed=7, recording="rec", fractions=(0.7, 0.1, 0.2))
    b = assign_split(ids[::-1], seed=7, recording="rec", fractions=(0.7, 0.1, 0.2))[::-1]
    np.testing.assert_array_equal(a, b)
    assert np.bincount(a).tolist() == [700, 100, 200]
    c = assign_split(ids, seed=8, recording="rec", fractions=(0.7, 0.1, 0.2))
    assert (a != c).any()


def test_datamodule_splits_never_share_a_target_vehicle(tmp_path):
    from safecast.data import NGSIMDataModule

    write_raw(tmp_path / "rec.txt", scene(n_vehicles=30))
    dm = NGSIMDataModule(paths=[str(tmp_path)], cache_dir=str(tmp_path / "cache"), seed=3)
    dm.setup()
    owners = [
        {int(x) for x in dm.sets[0].target[dm.datasets[name].local]}
        for name in ("train", "val", "test")
    ]
    assert not (owners[0] & owners[1] or owners[0] & owners[2] or owners[1] & owners[2])
    batch = collate([dm.datasets["train"][i] for i in range(4)])
    assert batch["hist"].shape[:2] == (4, 16) and batch["fut"].shape == (4, 25, 2)


def _sorted_neighbours(sset):
    for i in range(len(sset)):
        part = slice(sset.nbr_ptr[i], sset.nbr_ptr[i + 1])
        sset.nbr[part] = np.sort(sset.nbr[part])
    return sset


@pytest.mark.parametrize("layout", [CSLSTM, HLTP], ids=["cslstm", "hltp"])
@pytest.mark.parametrize("v73", [False, True], ids=["v5", "v7.3"])
def test_mat_round_trip_gives_the_raw_samples(tmp_path, layout, v73):
    rows = scene(n_vehicles=9, frames=140)
    tracks, raw = one_set(write_raw(tmp_path / "rec.txt", rows))
    path = tmp_path / "TestSet.mat"
    write_mat(path, [tracks], [raw], layout=layout, v73=v73)
    sets, extra = read_samples(path, W)
    assert extra["split"] == 2 and extra["drops"]["dropped"] == {}
    mat = _sorted_neighbours(sets[0])
    raw = _sorted_neighbours(raw)
    np.testing.assert_array_equal(mat.target, raw.target)
    np.testing.assert_array_equal(mat.frame, raw.frame)
    np.testing.assert_array_equal(mat.lat, raw.lat)
    np.testing.assert_array_equal(mat.lon, raw.lon)
    np.testing.assert_array_equal(mat.nbr_ptr, raw.nbr_ptr)
    np.testing.assert_array_equal(mat.nbr, raw.nbr)
    for i in range(0, len(raw), 37):
        a, b = make_sample(raw, i, 0), make_sample(mat, i, 0)
        for key in ("hist_mask", "fut_mask", "fut", "origin"):
            np.testing.assert_allclose(a[key], b[key], atol=1e-5)
        np.testing.assert_allclose(a["hist"][..., :2], b["hist"][..., :2], atol=1e-5)
        if layout is HLTP:
            np.testing.assert_allclose(a["hist"], b["hist"], atol=1e-4)
            np.testing.assert_array_equal(a["lane"], b["lane"])
            np.testing.assert_array_equal(a["agent_type"], b["agent_type"])


def _raw_lines(tmp_path):
    path = write_raw(tmp_path / "bad.txt", scene(n_vehicles=3, frames=10))
    return path, path.read_text().splitlines()


def test_truncated_line_names_file_and_line(tmp_path):
    path, lines = _raw_lines(tmp_path)
    lines[4] = " ".join(lines[4].split()[:9])
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFormatError, match=r"bad\.txt, line 5: expected 18 .* found 9"):
        read_ngsim(path)


def test_extra_field_names_the_line(tmp_path):
    path, lines = _raw_lines(tmp_path)
    lines[2] += " 7.0"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFormatError, match="line 3: expected 18"):
        read_ngsim(path)


def test_non_numeric_field_names_line_and_column(tmp_path):
    path, lines = _raw_lines(tmp_path)
    fields = lines[6].split()
    fields[5] = "12x.5"
    lines[6] = " ".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFormatError, match=r"line 7: field Local_Y: expected a number"):
        read_ngsim(path)


def test_csv_missing_column_is_named(tmp_path):
    path = write_csv(tmp_path / "x.csv", scene(n_vehicles=2, frames=5).drop(columns="Lane_ID"))
    with pytest.raises(DataFormatError, match=r"missing column\(s\) \['Lane_ID'\]"):
        read_ngsim(path)


def test_csv_non_numeric_names_line(tmp_path):
    rows = scene(n_vehicles=2, frames=5).astype({"Local_X": object})
    rows.loc[3, "Local_X"] = "oops"
    with pytest.raises(DataFormatError, match="line 5: field Local_X"):
        read_ngsim(write_csv(tmp_path / "x.csv", rows))


def test_duplicates_and_nan_rows_are_dropped_and_counted(tmp_path):
    rows = scene(n_vehicles=3, frames=10)
    rows = pd.concat([rows, rows.iloc[[4, 5]]])
    rows.loc[rows.index[7], "Local_Y"] = np.nan
    tracks, report = read_ngsim(write_raw(tmp_path / "dup.txt", rows))
    assert report.total_rows == 32
    assert sum(report.dropped.values()) == 3
    assert any("duplicate" in k for k in report.dropped)
    assert any("NaN" in k for k in report.dropped)
    assert len(tracks[0]) == 29


def test_empty_file_is_an_error(tmp_path):
    path = tmp_path / "empty.txt"
    path.write_text("\n\n")
    with pytest.raises(DataFormatError, match="empty file"):
        read_ngsim(path)


def test_mat_with_wrong_layout_is_an_error(tmp_path):
    path = tmp_path / "TrainSet.mat"
    cells = np.empty((1, 1), dtype=object)
    cells[0, 0] = np.zeros((4, 3))
    scipy.io.savemat(path, {"traj": np.zeros((2, 10)), "tracks": cells})
    with pytest.raises(DataFormatError, match="unknown layout: tracks cells have \\[4\\] rows"):
        read_samples(path, W)
    scipy.io.savemat(path, {"traj": np.zeros((2, 47))})
    with pytest.raises(DataFormatError, match="missing variable 'tracks'"):
        read_samples(path, W)


def test_csv_periods_of_one_location_stay_separate_recordings(tmp_path):
    first = scene(n_vehicles=6, frames=80)
    second = scene(n_vehicles=6, frames=80, seed=3)
    second["Global_Time"] += 15 * 60 * 1000
    second["Local_Y"] += 300.0
    rows = pd.concat([first, second]).assign(Location="us-101")
    tracks, report = read_ngsim(write_csv(tmp_path / "all.csv", rows))
    assert [t.name for t in tracks] == ["all:us-101:p0", "all:us-101:p1"]
    assert report.dropped == {}
    assert all(len(t) == 6 * 80 for t in tracks)


def test_csv_locations_keep_the_named_ones_and_count_the_rest(tmp_path):
    rows = pd.concat(
        [scene().assign(Location="US-101"), scene(seed=1).assign(Location="lankershim")]
    )
    path = write_csv(tmp_path / "all.csv", rows)
    tracks, report = read_ngsim(path, locations=["us-101", "i-80"])
    assert [t.name for t in tracks] == ["all:US-101"]
    assert report.dropped["Location not in data.locations"] == (rows.Location == "lankershim").sum()
    with pytest.raises(DataFormatError, match=r"all\.csv.*Location.*'lankershim', 'us-101'"):
        read_ngsim(path, locations=["peachtree"])
