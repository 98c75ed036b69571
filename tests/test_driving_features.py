"""The driving features of ``safecast data-stats --compare_config`` on hand-made tracks whose
answers are known (``safecast.data.driving_features``)."""

from __future__ import annotations

import numpy as np
import pytest

from safecast.core.contract import AgentType
from safecast.data import driving_features as drive
from safecast.data.tracks import DenseTracks, Tracks, densify

RATE = 10.0
LENGTH = 5.0


def dense(*vehicles: tuple[np.ndarray, np.ndarray, np.ndarray], step: int = 2) -> DenseTracks:
    """Vehicles 1, 2, … from ``(x, y, lane)`` per frame (frames from 0 at 10 Hz, metres,
    front-centre positions of 5 m long boxes)."""
    parts = [np.broadcast_arrays(*(np.asarray(v, float) for v in columns)) for columns in vehicles]
    vehicle = np.concatenate([np.full(x.size, k + 1) for k, (x, _, _) in enumerate(parts)])
    frame = np.concatenate([np.arange(x.size) for x, _, _ in parts])
    x, y, lane = (np.concatenate([p[i] for p in parts]) for i in range(3))
    n = vehicle.size
    tracks = Tracks(
        "hand-made", RATE, vehicle, frame, x, y, lane.astype(np.int16),
        np.full(n, int(AgentType.SMALL_VEHICLE)), veh_length=np.full(n, LENGTH),
        veh_width=np.full(n, 2.0), front_reference=True,
    )  # fmt: skip
    return densify(tracks, diff_frames=step)


def test_constant_acceleration_gives_its_acceleration_and_no_jerk() -> None:
    t = np.arange(60) / RATE
    d = dense((1.8, 5.0 * t + 0.5 * 1.5 * t**2, 1))
    acceleration, jerk = drive.longitudinal_acceleration(d, 2), drive.jerk(d, 2)
    assert np.isnan(acceleration[:4]).all() and np.isnan(jerk[:6]).all()
    np.testing.assert_allclose(acceleration[4:], 1.5, atol=1e-9)
    np.testing.assert_allclose(jerk[6:], 0.0, atol=1e-7)
    # the backward difference over 0.2 s is the speed 0.1 s back
    np.testing.assert_allclose(drive.speed(d, 2)[2:], 5.0 + 1.5 * (t[2:] - 0.1), atol=1e-9)
    assert np.allclose(drive.lateral_velocity(d, 2)[2:], 0.0)
    assert np.allclose(drive.lateral_acceleration(d, 2)[4:], 0.0)


def test_a_missing_frame_leaves_the_derivatives_that_need_it_undefined() -> None:
    t = np.arange(30) / RATE
    d = dense((1.8, 10.0 * t, 1))
    d.valid[10] = False
    d.pos[10] = np.nan
    speed = drive.speed(d, 2)
    assert np.isnan(speed[[10, 12]]).all() and np.isfinite(speed[[9, 11, 13]]).all()


def test_gap_and_headway_to_the_leader_in_the_same_lane_only() -> None:
    t = np.arange(40) / RATE
    follower = (1.8, 10.0 * t, 1)
    leader = (1.8, 30.0 + 10.0 * t, 1)
    beside = (5.5, 10.0 + 10.0 * t, 2)  # nearer, but in the next lane
    d = dense(follower, leader, beside)
    rows = slice(int(d.start[0]) + 2, int(d.start[0] + d.length[0]))
    np.testing.assert_allclose(drive.gap_to_leader(d)[rows], 30.0 - LENGTH)
    np.testing.assert_allclose(drive.time_headway(d, 2)[rows], 3.0)
    no_leader = np.r_[d.start[1] : d.start[1] + d.length[1], d.start[2] : d.start[2] + d.length[2]]
    assert np.isnan(drive.gap_to_leader(d)[no_leader]).all()
    assert (drive.leader(d)[rows] == d.start[1] + np.arange(2, 40)).all()


def test_a_stopped_follower_has_a_gap_but_no_headway() -> None:
    still = np.zeros(20)
    d = dense((1.8, still, 1), (1.8, still + 12.0, 1))
    assert np.allclose(drive.gap_to_leader(d)[: d.length[0]], 12.0 - LENGTH)
    assert np.isnan(drive.time_headway(d, 2)[: d.length[0]]).all()


def lane_change(seconds: float, frames: int = 120, switch: int = 60) -> tuple:
    """A vehicle moving right from the centre of lane 1 to lane 2's at a constant lateral speed
    over ``seconds``, the lane switching at the move's middle (frame ``switch``)."""
    f = np.arange(frames)
    half = seconds * RATE / 2
    x = 1.83 + 3.66 * np.clip((f - switch + half) / (2 * half), 0.0, 1.0)
    return x, 15.0 * f / RATE, np.where(f <= switch, 1, 2)


@pytest.mark.parametrize("seconds", [3.0, 5.0])
def test_a_lane_change_at_constant_lateral_speed_lasts_its_time(seconds: float) -> None:
    d = dense(lane_change(seconds))
    changes = drive.lane_changes(d)
    assert changes.tolist() == [60]
    np.testing.assert_allclose(drive.lane_change_duration(d, changes), seconds, atol=1e-9)


def test_a_lane_change_cut_by_the_track_end_has_no_duration() -> None:
    x, y, lane = lane_change(3.0)
    d = dense((x[:62], y[:62], lane[:62]))
    assert np.isnan(drive.lane_change_duration(d, drive.lane_changes(d))).all()


def test_there_and_back_are_two_lane_changes_of_their_own_durations() -> None:
    x, _, lane = lane_change(3.0, frames=100, switch=30)
    # then the same move mirrored in time: back to lane 1
    d = dense((np.r_[x, x[::-1]], 15.0 * np.arange(200) / RATE, np.r_[lane, lane[::-1]]))
    changes = drive.lane_changes(d)
    assert changes.size == 2
    np.testing.assert_allclose(drive.lane_change_duration(d, changes), 3.0, atol=1e-9)


def test_lane_change_rate_per_window_hour() -> None:
    d = dense(lane_change(3.0))
    first, last = np.array([20, 0]), np.array([100, 40])  # 8 s with the switch, 4 s without
    np.testing.assert_allclose(drive.lane_change_rate(d, first, last), [3600 / 8, 0.0])


def test_speed_oscillation_is_the_speed_spread_in_a_window() -> None:
    f = np.arange(81)
    y = np.where(f <= 40, 10.0 * f, 400.0 + 20.0 * (f - 40)) / RATE  # 10 m/s, then 20 m/s
    d = dense((1.8, y, 1), (1.8, 12.0 * f / RATE, 2), step=1)
    first, last = d.start, d.start + d.length - 1
    # row 0 has no speed; 40 rows at 10 m/s and 40 at 20 m/s: the std is 5 m/s; steady: 0
    np.testing.assert_allclose(drive.speed_oscillation(d, 1, first, last), [5.0, 0.0], atol=1e-9)
