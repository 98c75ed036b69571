"""ApolloScape reader: heading frame, full windows, radius neighbours, maneuvers, file splits."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from safecast.core.contract import AgentType, LatManeuver, LonManeuver, collate
from safecast.data.accelerations import training_accelerations
from safecast.data.apolloscape import (
    ApolloScapeDataModule,
    apollo_window,
    build_apollo_samples,
    full_windows,
    read_apolloscape,
)
from safecast.data.dataset import make_sample
from safecast.data.errors import DataFormatError
from safecast.data.samples import file_splits
from safecast.models.safecast import SafeCast, SafeCastConfig
from safecast.training.losses import forecast_loss
from tests.apollo_factory import REAL, W, moving, obj, samples, write


def sample_at(sset, oid, frame):
    veh = int(np.searchsorted(sset.dense.vehicle_id, oid))
    hit = np.nonzero((sset.target == veh) & (sset.frame == frame))[0]
    assert hit.size == 1, f"no sample for object {oid} at frame {frame}"
    return int(hit[0])


def test_reader_keeps_world_coordinates_types_and_no_lanes(tmp_path):
    path = write(tmp_path / "rec.txt", moving(3, 3, (1.0, 0.0)), moving(1, 1, (0.0, 8.0)))
    tracks, report = read_apolloscape(path)
    assert report.total_rows == 40 and not report.dropped
    assert tracks.rate_hz == 2.0 and tracks.name == "rec"
    assert tracks.vehicle.tolist() == [1] * 20 + [3] * 20
    np.testing.assert_allclose(tracks.y[:3], [50.0, 54.0, 58.0])
    assert set(tracks.agent_type.tolist()) == {1, 3} and (tracks.lane == -1).all()


def test_target_driving_north_west_has_its_future_along_plus_y(tmp_path):
    """The file's heading column (here 0, i.e. east) is ignored: displacement decides."""
    velocity = 5.0 * np.array([-1.0, 1.0]) / np.sqrt(2)
    sset = samples(write(tmp_path / "nw.txt", moving(1, 1, velocity, heading=0.0)))
    i = sample_at(sset, 1, 8)
    assert sset.heading[i] == pytest.approx(-np.pi / 4)
    s = make_sample(sset, i, 0)
    np.testing.assert_allclose(s["fut"][:, 0], 0.0, atol=1e-3)
    np.testing.assert_allclose(s["fut"][:, 1], 2.5 * np.arange(1, 7), atol=1e-3)
    np.testing.assert_allclose(s["hist"][:, 0, 1], 2.5 * np.arange(-5, 1), atol=1e-3)
    np.testing.assert_allclose(s["hist"][-1, 0, 2:4], [0.0, 5.0], atol=1e-3)
    np.testing.assert_allclose(s["origin"], [100.0, 50.0] + 4.0 * velocity, atol=1e-3)
    assert s["hist"].shape == (6, 1, 6) and s["fut"].shape == (6, 2)
    assert s["hist_mask"].all() and s["fut_mask"].all() and (s["lane"] == -1).all()
    assert s["lat_maneuver"] == LatManeuver.KEEP and s["lon_maneuver"] == LonManeuver.CONSTANT


def test_slow_pedestrian_takes_the_shortest_span_of_at_least_half_a_metre(tmp_path):
    sset = samples(write(tmp_path / "ped.txt", moving(1, 3, (0.6, 0.0), size=(0.4, 0.5, 1.7))))
    i = sample_at(sset, 1, 8)
    assert sset.heading[i] == pytest.approx(np.pi / 2)
    s = make_sample(sset, i, 0)
    np.testing.assert_allclose(s["fut"][:, 1], 0.3 * np.arange(1, 7), atol=1e-3)


def test_standing_object_keeps_the_world_axes_and_constant_labels(tmp_path):
    xy = np.random.default_rng(0).normal(0, 0.03, (20, 2)) + np.array([30.0, 40.0])
    sset = samples(write(tmp_path / "parked.txt", obj(1, 1, range(20), xy)))
    assert len(sset) == 9 and (sset.heading == 0).all()
    assert (sset.lat == LatManeuver.KEEP).all() and (sset.lon == LonManeuver.CONSTANT).all()


def test_only_types_1_to_4_with_full_windows_are_targets(tmp_path):
    ped = moving(2, 3, (1.0, 0.0), start=(90.0, 50.0))
    other = moving(5, 5, (0.0, 3.0), start=(95.0, 45.0))
    gap = moving(4, 4, (0.0, 4.0), start=(105.0, 50.0), frames=range(30))
    gap = gap[gap.frame_id != 10]
    sset = samples(write(tmp_path / "types.txt", moving(1, 1, (0.0, 8.0)), ped, other, gap))
    ids = sset.dense.vehicle_id
    per_target = pd.Series(sset.frame).groupby(ids[sset.target]).agg(list).to_dict()
    assert sorted(per_target) == [1, 2, 4]
    assert per_target[1] == list(range(5, 14))
    assert all(not (f - 5 <= 10 <= f + 6) for f in per_target[4])
    i = sample_at(sset, 1, 8)
    assert 5 in ids[sset.neighbours(i)].tolist()
    s = make_sample(sset, i, 0)
    assert s["agent_type"][0] == AgentType.SMALL_VEHICLE
    assert AgentType.OTHER in s["agent_type"].tolist()


def test_neighbours_within_the_radius_nearest_first(tmp_path):
    rows = [moving(1, 1, (0.0, 5.0))]
    for oid, dx, dy in ((2, 29.0, 0.0), (3, 0.0, -31.0), (4, 3.0, 4.0), (5, -20.0, 20.0)):
        rows.append(moving(oid, 1, (0.0, 5.0), start=(100.0 + dx, 50.0 + dy)))
    path = write(tmp_path / "radius.txt", *rows)
    sset = samples(path)
    assert sset.dense.vehicle_id[sset.neighbours(sample_at(sset, 1, 8))].tolist() == [4, 5, 2]
    wide = samples(path, apollo_window(radius_m=35.0))
    assert sset.dense.vehicle_id[wide.neighbours(sample_at(wide, 1, 8))].tolist() == [4, 5, 2, 3]
    s = make_sample(sset, sample_at(sset, 1, 8), 0)
    np.testing.assert_allclose(s["hist"][-1, 1, :2], [3.0, 4.0], atol=1e-3)


@pytest.mark.parametrize(
    ("drift", "label"),
    [(-0.4, LatManeuver.LEFT), (0.4, LatManeuver.RIGHT), (0.1, LatManeuver.KEEP)],
)
def test_lateral_maneuver_from_lateral_displacement(tmp_path, drift, label):
    """Driving south (-y in the world); a left turn drifts towards +x (east)."""
    frames = np.arange(20)
    x = 100.0 - drift * np.maximum(frames - 8, 0)
    xy = np.stack([x, 50.0 - 3.0 * frames], axis=1)
    sset = samples(write(tmp_path / "lat.txt", obj(1, 1, frames, xy)))
    i = sample_at(sset, 1, 8)
    assert sset.heading[i] == pytest.approx(np.pi)
    assert sset.lat[i] == label
    s = make_sample(sset, i, 0)
    assert s["fut"][-1, 0] == pytest.approx(6 * drift, abs=1e-3)


@pytest.mark.parametrize(
    ("speed", "label"),
    [(lambda t: 2.0 + 1.5 * t, LonManeuver.ACCELERATE),
     (lambda t: 12.0 - 1.5 * t, LonManeuver.DECELERATE),
     (lambda t: 6.0 + 0.1 * t, LonManeuver.CONSTANT)],
)  # fmt: skip
def test_longitudinal_maneuver_from_the_speed_ratio(tmp_path, speed, label):
    frames = np.arange(20)
    y = np.concatenate([[0.0], np.cumsum(speed(frames[1:] / 2.0) / 2.0)])
    xy = np.stack([np.full(20, 10.0), y], axis=1)
    sset = samples(write(tmp_path / "lon.txt", obj(1, 2, frames, xy)))
    assert sset.lon[sample_at(sset, 1, 6)] == label


def _bad(tmp_path, edit):
    path = write(tmp_path / "bad.txt", moving(1, 1, (0.0, 5.0), frames=range(6)),
                 moving(2, 3, (1.0, 0.0), frames=range(6)))  # fmt: skip
    lines = path.read_text().splitlines()
    edit(lines)
    path.write_text("\n".join(lines) + "\n")
    return path


def _set(line, text):
    return lambda lines: lines.__setitem__(line - 1, text(lines[line - 1]))


BAD_INPUT = {
    "extra-field": (_set(5, lambda s: s + " 1.0"), r"line 5: expected 10 whitespace-sep"),
    "missing-field": (_set(3, lambda s: " ".join(s.split()[:9])), r"line 3: expected 10 .*found 9"),
    "non-numeric": (_set(7, lambda s: s.replace(".", "x", 1)), r"line 7: field x: expected a num"),
    "unknown-type": (_set(4, lambda s: "1 2 7" + s[5:]), r"line 4: object_type: expected 1-5"),
    "fractional-frame": (_set(6, lambda s: "2.5" + s[1:]), r"line 6: field frame_id: expected an"),
    "non-monotonic": (lambda ls: ls.insert(8, "0 9 1 1 2 3 4 1.8 1.5 0"), r"line 9: frame_id decr"),
}


@pytest.mark.parametrize("case", list(BAD_INPUT))
def test_bad_input_names_file_and_line(tmp_path, case):
    edit, message = BAD_INPUT[case]
    with pytest.raises(DataFormatError, match=r"bad\.txt, " + message):
        read_apolloscape(_bad(tmp_path, edit))


def test_duplicate_and_nan_rows_are_dropped_and_counted(tmp_path):
    def edit(lines):
        lines.append(lines[-1])
        lines.insert(3, "")
        fields = lines[5].split()
        fields[4] = "nan"
        lines[5] = " ".join(fields)

    tracks, report = read_apolloscape(_bad(tmp_path, edit))
    assert report.total_rows == 13 and len(tracks) == 11
    assert report.dropped == {
        "NaN or inf in y": 1,
        "duplicate (frame_id, object_id), first kept": 1,
    }


def test_empty_file_is_an_error(tmp_path):
    (tmp_path / "empty.txt").write_text("\n")
    with pytest.raises(DataFormatError, match=r"empty\.txt: empty file"):
        read_apolloscape(tmp_path / "empty.txt")


def test_file_split_is_seeded_and_70_10_20_of_the_files():
    names = [f"result_{k}_frame" for k in range(40)]
    a = file_splits(names, 42, (0.7, 0.1, 0.2))
    assert a == file_splits(names[::-1], 42, (0.7, 0.1, 0.2))
    assert np.bincount(list(a.values())).tolist() == [28, 4, 8]
    assert a != file_splits(names, 43, (0.7, 0.1, 0.2))


def test_datamodule_splits_by_file_and_reloads_from_cache(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    for k in range(10):
        write(data / f"rec{k}.txt", moving(1, 1, (0.0, 5.0 + k)), moving(2, 3, (1.0, 0.0)))
    first = ApolloScapeDataModule(paths=[str(data)], cache_dir=str(tmp_path / "cache"))
    first.setup()
    names = {n: {first.sets[k].dense.name for k in np.unique(first.datasets[n].recording)}
             for n in ("train", "val", "test")}  # fmt: skip
    assert [len(v) for v in names.values()] == [7, 1, 2]
    assert not (names["train"] & names["val"] or names["train"] & names["test"])
    again = ApolloScapeDataModule(paths=[str(data)], cache_dir=str(tmp_path / "cache"))
    again.setup()
    for a, b in zip(first.sets, again.sets, strict=True):
        np.testing.assert_array_equal(a.heading, b.heading)
    batch = collate([again.datasets["train"][i] for i in range(4)])
    assert batch["hist"].shape[:2] == (4, 6) and batch["fut"].shape == (4, 6, 2)
    assert any(len(s.nbr) for s in first.sets)
    narrow = ApolloScapeDataModule(paths=[str(data)], radius_m=5.0, cache_dir=str(tmp_path / "c"))
    narrow.setup()
    assert all(len(s.nbr) == 0 for s in narrow.sets)


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    if not REAL.is_dir() or not any(REAL.glob("*.txt")):
        pytest.skip(f"real ApolloScape files not found at {REAL} (shared data absent)")
    dm = ApolloScapeDataModule(paths=[str(REAL)], cache_dir=str(tmp_path_factory.mktemp("c")))
    dm.setup()
    return dm


def test_real_files_sample_counts_per_type_and_split(real):
    types = np.concatenate([s.dense.vehicle_type[s.target] for s in real.sets])
    assert len(real.sets) == 40
    assert np.bincount(types, minlength=6)[1:].tolist() == [8305, 1621, 4114, 2758, 0]
    sizes = [len(real.datasets[n]) for n in ("train", "val", "test")]
    assert sum(sizes) == types.size
    files = [{real.sets[k].dense.name for k in np.unique(real.datasets[n].recording)}
             for n in ("train", "val", "test")]  # fmt: skip
    assert [len(f) for f in files] == [28, 4, 8]
    assert not (files[0] & files[1] or files[0] & files[2] or files[1] & files[2])


def test_real_samples_are_finite_and_in_the_target_frame(real):
    for name in ("train", "val", "test"):
        data = real.datasets[name]
        for i in np.linspace(0, len(data) - 1, 25).astype(int):
            s = data[i]
            assert all(np.isfinite(np.asarray(v, float)).all() for v in s.values())
            assert s["hist_mask"][:, 0].all() and s["fut_mask"].all()
            np.testing.assert_allclose(s["hist"][-1, 0, :2], 0.0, atol=1e-5)
            if np.hypot(*s["hist"][-2, 0, :2]) >= 0.5:
                assert abs(s["hist"][-2, 0, 0]) < 1e-3 and s["hist"][-2, 0, 1] < 0


def test_real_speeds_are_physical_per_type(real):
    """Step speeds over the targets' 12-point windows (from positions, 0.5 s steps).

    Measured on the 40 files: median 4.4 / 4.3 / 1.3 / 4.2 m/s and p99 17.9 / 17.2 / 6.6 /
    15.9 m/s for types 1-4. Outliers are real and kept: 12 vehicle steps > 40 m/s (max 67.5 m/s,
    e.g. result_9052_5_frame objects 4-5 at frames 11-15), and 2.5 % of pedestrian steps > 5 m/s
    (max 18.7 m/s), mostly where a whole frame jumps (6 % of frame transitions move every
    object > 2x its median step: irregular timestamps at "2 Hz"), the rest large "pedestrian"
    boxes that look like misclassified cyclists.
    """
    speeds = {t: [] for t in range(1, 5)}
    for sset in real.sets:
        d = sset.dense
        rows, _ = d.rows(sset.target[:, None], sset.frame[:, None] + np.arange(-5, 7))
        step = np.diff(d.pos[rows], axis=1)
        speed = np.hypot(step[..., 0], step[..., 1]) * d.rate_hz
        kind = d.vehicle_type[sset.target]
        for t in speeds:
            speeds[t].append(speed[kind == t].ravel())
    bounds = {1: (2.0, 8.0, 25.0), 2: (2.0, 8.0, 25.0), 3: (0.5, 2.0, 8.0), 4: (2.0, 8.0, 20.0)}
    for t, (lo, hi, p99) in bounds.items():
        v = np.concatenate(speeds[t])
        assert lo < np.median(v) < hi, (t, np.median(v))
        assert np.percentile(v, 99) < p99, (t, np.percentile(v, 99))
    vehicles = np.concatenate(speeds[1] + speeds[2])
    assert (vehicles > 40).sum() <= 12 and vehicles.max() < 70
    peds = np.concatenate(speeds[3])
    assert (peds > 5).mean() < 0.03 and peds.max() < 20


def test_training_accelerations_are_along_and_across_each_agents_travel(tmp_path):
    """A vehicle driving west and braking at 1 m/s²: longitudinal -1, lateral 0 (not world x/y)."""
    data = tmp_path / "data"
    data.mkdir()
    t = np.arange(30) / 2.0
    west = np.column_stack([500.0 - (20.0 * t - 0.5 * t**2), np.full(t.size, 50.0)])
    for k in range(10):
        write(data / f"rec{k}.txt", obj(1, 1, range(30), west))
    dm = ApolloScapeDataModule(paths=[str(data)], cache_dir=str(tmp_path / "cache"))
    dm.setup()
    lon, lat = training_accelerations(dm.sets, dm.split)
    steady = np.abs(lon + 1.0) < 1e-4
    assert steady.mean() > 0.9
    np.testing.assert_allclose(lat, 0.0, atol=1e-6)


def test_validation_from_vehicles_of_every_training_file(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    for k in range(10):
        objects = [moving(v, 1, (float(v), 5.0 + k), start=(10.0 * v, 0.0)) for v in range(1, 11)]
        write(data / f"rec{k}.txt", *objects)
    dm = ApolloScapeDataModule(
        paths=[str(data)], cache_dir=str(tmp_path / "cache"), val_split="vehicles"
    )
    dm.setup()
    files = {n: set(np.unique(dm.datasets[n].recording).tolist()) for n in ("train", "val", "test")}
    assert len(files["test"]) == 2 and not files["test"] & (files["train"] | files["val"])
    assert len(files["val"]) > 2  # drawn across the training files, not from one or two
    for sset, labels in zip(dm.sets, dm.split, strict=True):
        targets = sset.dense.vehicle_id[sset.target]
        assert not set(targets[labels == 0]) & set(targets[labels == 1])
    with pytest.raises(ValueError, match="val_split"):
        ApolloScapeDataModule(paths=[str(data)], val_split="frames")


def test_partial_targets_add_entering_and_leaving_objects_with_masks(tmp_path):
    """Object 2 enters at frame 10 and object 3 leaves after frame 9: as partial targets they
    train wherever ``t`` and ``t - 1`` and one future point are observed, their missing points
    masked; the full windows and their labels are the same in both modes."""
    path = write(
        tmp_path / "partial.txt",
        moving(1, 1, (0.0, 5.0)),
        moving(2, 3, (1.0, 0.0), start=(90.0, 50.0), frames=range(10, 20)),
        moving(3, 4, (0.0, 4.0), start=(105.0, 50.0), frames=range(10)),
    )
    tracks, _ = read_apolloscape(path)
    full = build_apollo_samples(tracks, W)
    part = build_apollo_samples(tracks, W, targets="partial")
    ids = part.dense.vehicle_id
    frames = pd.Series(part.frame).groupby(ids[part.target]).agg(list).to_dict()
    assert frames[1] == list(range(1, 19))
    assert frames[2] == list(range(11, 19)) and frames[3] == list(range(1, 9))
    assert 2 not in ids[full.target] and 3 not in ids[full.target]
    keep = full_windows(part)
    assert keep.sum() == len(full) == 9
    np.testing.assert_array_equal(part.frame[keep], full.frame)
    np.testing.assert_array_equal(part.lat[keep], full.lat)
    np.testing.assert_array_equal(part.lon[keep], full.lon)
    entering = make_sample(part, sample_at(part, 2, 11), 0)
    assert entering["hist_mask"][:, 0].tolist() == [False] * 4 + [True] * 2
    assert entering["fut_mask"].all()
    leaving = make_sample(part, sample_at(part, 3, 6), 0)
    assert leaving["fut_mask"].tolist() == [True] * 3 + [False] * 3
    np.testing.assert_allclose(leaving["fut"][:3, 1], [2.0, 4.0, 6.0], atol=1e-3)
    assert (leaving["fut"][3:] == 0).all()
    assert part.lon[sample_at(part, 3, 6)] == LonManeuver.CONSTANT


def test_partial_targets_train_only_and_leave_validation_and_test_unchanged(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    for k in range(10):
        objects = [moving(v, 1, (float(v), 5.0 + k), start=(10.0 * v, 0.0)) for v in range(1, 6)]
        objects.append(moving(9, 3, (1.0, 0.0), start=(0.0, 5.0), frames=range(12 + k % 3, 20)))
        write(data / f"rec{k}.txt", *objects)

    def splits(targets):
        dm = ApolloScapeDataModule(
            paths=[str(data)], cache_dir=str(tmp_path / targets), val_split="vehicles",
            train_targets=targets,
        )  # fmt: skip
        dm.setup()
        return dm, {n: len(dm.datasets[n]) for n in ("train", "val", "test")}

    _, full = splits("full")
    dm, part = splits("partial")
    assert part["val"] == full["val"] and part["test"] == full["test"]
    assert part["train"] > full["train"]
    train = [dm.datasets["train"][i] for i in range(len(dm.datasets["train"]))]
    assert not all(s["fut_mask"].all() & s["hist_mask"][:, 0].all() for s in train)
    batch = collate(train)
    net = SafeCast(SafeCastConfig(t_f=6, dt=0.5))
    loss = forecast_loss(net(batch), batch)["loss"]
    loss.backward()
    assert torch.isfinite(loss)
    assert all(torch.isfinite(p.grad).all() for p in net.parameters() if p.grad is not None)
    with pytest.raises(ValueError, match="train_targets"):
        ApolloScapeDataModule(paths=[str(data)], train_targets="some")
