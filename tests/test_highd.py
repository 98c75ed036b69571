"""highD reader: bbox centre, direction flips, lanes, 25 Hz → 5 Hz by frame, splits, bad input."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from safecast.core.contract import AgentType, LatManeuver, collate
from safecast.data.dataset import make_sample
from safecast.data.errors import DataFormatError
from safecast.data.highd import HighDDataModule, highd_window, read_highd
from safecast.data.samples import NGSIM_NEIGHBOUR_RANGE_M, build_samples
from tests.highd_factory import LOWER, UPPER, cruise, lane_centre, vehicle, write_recording


def by_direction(tracks):
    return {t.name.rsplit("_dir", 1)[1]: t for t in tracks}


def sample_at(sset, vid, frame):
    veh = int(np.searchsorted(sset.dense.vehicle_id, vid))
    hit = np.nonzero((sset.target == veh) & (sset.frame == frame))[0]
    assert hit.size == 1, f"no sample for vehicle {vid} at frame {frame}"
    return int(hit[0])


def test_direction_2_uses_the_bbox_centre_and_lanes_grow_rightwards(tmp_path):
    path = write_recording(tmp_path, [cruise(1, 2, 5, 10.0, 30.0), cruise(2, 2, 6, 12.0, 25.0)])
    tracks, report, rate = read_highd(path)
    assert rate == 25.0 and report.kept_rows == 800
    t = by_direction(tracks)["2"]
    first = t.frame == 1
    np.testing.assert_allclose(t.y[first], [10.0, 12.0], atol=1e-3)
    np.testing.assert_allclose(t.x[first], lane_centre([5, 6]) - LOWER[0], atol=1e-3)
    assert t.lane[first].tolist() == [1, 2]
    assert np.all(np.diff(t.y[t.vehicle == 1]) > 0)
    np.testing.assert_allclose(t.speed[t.vehicle == 1], 30.0, atol=1e-3)


def test_a_lane_id_of_the_other_carriageway_becomes_unknown(tmp_path):
    frames = np.arange(1, 51)
    rows = vehicle(1, frames, 10.0 + frames, np.where(frames == 20, 3, 5), 2)
    tracks, report, _ = read_highd(write_recording(tmp_path, [rows]))
    assert report.kept_rows == 50
    assert tracks[0].lane[19] == -1 and (np.delete(tracks[0].lane, 19) == 1).all()


def test_direction_1_is_flipped_travel_is_plus_y_and_right_is_plus_x(tmp_path):
    """Driving -x in a y-down image, the right-hand side is -y_image: the top lane (id 2)."""
    rows = [cruise(3, 1, 2, 400.0, 30.0), cruise(4, 1, 3, 400.0, 30.0)]
    tracks, _, _ = read_highd(write_recording(tmp_path, rows))
    assert list(by_direction(tracks)) == ["1"]
    t = tracks[0]
    for vid in (3, 4):
        assert np.all(np.diff(t.y[t.vehicle == vid]) > 0)
        np.testing.assert_allclose(t.speed[t.vehicle == vid], 30.0, atol=1e-3)
    x3, x4 = t.x[(t.vehicle == 3) & (t.frame == 1)][0], t.x[(t.vehicle == 4) & (t.frame == 1)][0]
    assert x3 == pytest.approx(UPPER[-1] - lane_centre(2), abs=1e-3)
    assert x3 > x4 > 0
    assert t.lane[t.vehicle == 3][0] == 2 and t.lane[t.vehicle == 4][0] == 1

    sset = build_samples(t, highd_window(25.0))
    i = sample_at(sset, 4, 150)
    assert sset.dense.vehicle_id[sset.neighbours(i)].tolist() == [3]
    s = make_sample(sset, i, 0)
    assert s["hist"][-1, 1, 0] == pytest.approx(lane_centre(3) - lane_centre(2), abs=1e-3)
    assert s["hist"][-1, 1, 1] == pytest.approx(0.0, abs=1e-3)
    assert np.all(np.diff(s["fut"][:, 1]) > 0)
    np.testing.assert_allclose(s["fut"][:, 0], 0.0, atol=1e-3)


@pytest.mark.parametrize(
    ("direction", "lanes", "label"),
    [(1, (3, 2), LatManeuver.RIGHT), (1, (2, 3), LatManeuver.LEFT),
     (2, (5, 6), LatManeuver.RIGHT), (2, (6, 5), LatManeuver.LEFT)],
)  # fmt: skip
def test_lane_changes_keep_their_side_in_both_directions(tmp_path, direction, lanes, label):
    frames = np.arange(1, 501)
    sign = -1.0 if direction == 1 else 1.0
    lane_id = np.where(frames >= 201, lanes[1], lanes[0])
    rows = vehicle(7, frames, 200.0 + sign * 30.0 * frames / 25.0, lane_id, direction)
    tracks, _, _ = read_highd(write_recording(tmp_path, [rows]))
    sset = build_samples(tracks[0], highd_window(25.0))
    lat = dict(zip(sset.frame.tolist(), sset.lat.tolist(), strict=True))
    assert lat[200] == label and lat[250] == label
    assert lat[95] == LatManeuver.KEEP and lat[305] == LatManeuver.KEEP


def test_windows_are_5_hz_by_frame_number_with_a_missing_frame(tmp_path):
    rows = cruise(1, 2, 5, 10.0, 30.0)
    rows = rows[rows.frame != 175]
    tracks, _, _ = read_highd(write_recording(tmp_path, [rows]))
    w = highd_window(25.0)
    assert (w.step, w.hist_len, w.fut_len, w.lat_window, w.lon_past, w.lon_future) == (
        5,
        16,
        25,
        100,
        75,
        125,
    )
    sset = build_samples(tracks[0], w)
    assert np.all(sset.frame % 5 == 0)
    s = make_sample(sset, sample_at(sset, 1, 200), 0)
    hist_frames = 200 + 5 * np.arange(-15, 1)
    ok = s["hist_mask"][:, 0]
    assert not ok[list(hist_frames).index(175)] and ok.sum() == 15
    np.testing.assert_allclose(s["hist"][ok, 0, 1], 30.0 * (hist_frames[ok] - 200) / 25, atol=1e-3)
    np.testing.assert_allclose(s["hist"][ok, 0, 3], 30.0, atol=1e-2)
    assert (s["hist"][~ok] == 0).all() and (s["lane"][~ok] == -1).all()
    np.testing.assert_allclose(s["fut"][:, 1], 30.0 * 0.2 * np.arange(1, 26), atol=1e-3)
    assert s["fut"].shape == (25, 2) and s["fut_mask"].all()


def test_window_follows_the_frame_rate_and_rejects_one_without_5_hz(tmp_path):
    w = highd_window(50.0)
    assert (w.step, w.lat_window, w.lon_past, w.lon_future) == (10, 200, 150, 250)
    path = write_recording(tmp_path, [cruise(1, 2, 5, 10.0, 30.0)], frame_rate=24)
    with pytest.raises(DataFormatError, match=r"01_recordingMeta\.csv: frameRate 24 Hz does not"):
        read_highd(path)


def test_neighbours_are_lane_based_within_90_feet_and_per_direction(tmp_path):
    rows = [
        cruise(1, 2, 5, 100.0, 30.0),
        cruise(2, 2, 5, 100.0 + NGSIM_NEIGHBOUR_RANGE_M - 0.5, 30.0),
        cruise(3, 2, 6, 100.0 - NGSIM_NEIGHBOUR_RANGE_M - 0.5, 30.0),
        cruise(4, 2, 6, 101.0, 30.0, kind="Truck"),
        cruise(5, 1, 3, 150.0, 30.0),
    ]
    tracks = by_direction(read_highd(write_recording(tmp_path, rows))[0])
    sset = build_samples(tracks["2"], highd_window(25.0))
    i = sample_at(sset, 1, 150)
    assert sorted(sset.dense.vehicle_id[sset.neighbours(i)].tolist()) == [2, 4]
    s = make_sample(sset, i, 0)
    assert s["agent_type"].tolist()[0] == AgentType.SMALL_VEHICLE
    assert AgentType.BIG_VEHICLE in s["agent_type"].tolist()


def _dm(tmp_path, seed=3):
    return HighDDataModule(paths=[str(tmp_path)], cache_dir=str(tmp_path / "cache"), seed=seed)


def _scene(folder, rec, n=20):
    lanes = [(2, 3, 5, 6)[k % 4] for k in range(n)]
    rows = [cruise(k + 1, 1 if lane < 4 else 2, lane, 50.0 + 9.0 * k, 25.0 + k % 3)
            for k, lane in enumerate(lanes)]  # fmt: skip
    return write_recording(folder, rows, rec=rec)


def test_datamodule_splits_by_vehicle_per_recording_and_direction(tmp_path):
    _scene(tmp_path, "01")
    _scene(tmp_path, "02", n=21)  # another recording: a copy of 01 would be read once
    dm = _dm(tmp_path)
    dm.setup()
    assert sorted(s.dense.name for s in dm.sets) == ["01_dir1", "01_dir2", "02_dir1", "02_dir2"]
    for k, sset in enumerate(dm.sets):
        owners = [
            {int(v) for v in sset.target[dm.datasets[name].local[dm.datasets[name].recording == k]]}
            for name in ("train", "val", "test")
        ]
        assert not (owners[0] & owners[1] or owners[0] & owners[2] or owners[1] & owners[2])
    again = _dm(tmp_path)
    again.setup()
    for name in ("train", "val", "test"):
        np.testing.assert_array_equal(dm.datasets[name].local, again.datasets[name].local)
        np.testing.assert_array_equal(dm.datasets[name].recording, again.datasets[name].recording)
    other = _dm(tmp_path, seed=4)
    other.setup()
    assert any(not np.array_equal(a, b) for a, b in zip(dm.split, other.split, strict=True))
    batch = collate([dm.datasets["train"][i] for i in range(3)])
    assert batch["hist"].shape[1] == 16 and batch["fut"].shape[1:] == (25, 2)


def test_missing_meta_file_is_named(tmp_path):
    path = write_recording(tmp_path, [cruise(1, 2, 5, 10.0, 30.0)])
    (tmp_path / "01_tracksMeta.csv").unlink()
    with pytest.raises(DataFormatError, match=r"01_tracksMeta\.csv: missing highD meta file"):
        read_highd(path)
    with pytest.raises(DataFormatError, match=r"01_tracksMeta\.csv"):
        _dm(tmp_path).setup()


def _lines(tmp_path):
    path = write_recording(tmp_path, [cruise(1, 2, 5, 10.0, 30.0, n=20)])
    return path, path.read_text().splitlines()


@pytest.mark.parametrize(("change", "found"), [(" ,7", 26), ("drop", 24)])
def test_wrong_field_count_names_file_and_line(tmp_path, change, found):
    path, lines = _lines(tmp_path)
    lines[4] = lines[4].rsplit(",", 1)[0] if change == "drop" else lines[4] + change
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(
        DataFormatError, match=rf"01_tracks\.csv, line 5: expected 25 comma-separated fields, "
        rf"found {found}"
    ):  # fmt: skip
        read_highd(path)


def test_non_numeric_field_names_line_and_column(tmp_path):
    path, lines = _lines(tmp_path)
    fields = lines[6].split(",")
    fields[2] = "1o2.3"
    lines[6] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFormatError, match=r"line 7: field x: expected a number, found '1o2"):
        read_highd(path)


def test_unknown_class_and_unknown_track_id_name_the_meta_file(tmp_path):
    path = write_recording(tmp_path, [cruise(1, 2, 5, 10.0, 30.0), cruise(2, 2, 6, 0.0, 30.0)])
    meta = tmp_path / "01_tracksMeta.csv"
    original = meta.read_text()
    meta.write_text(original.replace(",Car,", ",Bus,", 1))
    with pytest.raises(DataFormatError, match=r"tracksMeta\.csv, line 2: class: expected Car or"):
        read_highd(path)
    meta.write_text("\n".join(original.splitlines()[:2]) + "\n")
    with pytest.raises(DataFormatError, match=r"tracksMeta\.csv: track id 2 of 01_tracks\.csv"):
        read_highd(path)


def test_duplicate_rows_are_dropped_and_counted(tmp_path):
    rows = cruise(1, 2, 5, 10.0, 30.0, n=50)
    path = write_recording(tmp_path, [pd.concat([rows, rows.iloc[[3, 4]]])])
    tracks, report = read_highd(path)[:2]
    assert report.total_rows == 52 and sum(report.dropped.values()) == 2
    assert len(tracks[0]) == 50
