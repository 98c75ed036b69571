"""The simulated default's settings without SUMO: jitter processes, per-recording randomisation
and the bottleneck's stop-and-go spells."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from safecast.core.errors import ConfigError
from safecast.sim import CONGESTED
from safecast.sim.jitter import Jitter, track_offsets
from safecast.sim.run import wave_schedule

WANDER = Jitter(std=0.4, correlation=0.55, decay_s=2.0)


def test_a_wander_has_its_speed_spread_and_stays_bounded() -> None:
    rng = np.random.default_rng(0)
    tracks = [WANDER.offsets(200, rng) for _ in range(300)]
    speed = np.concatenate([np.diff(t) * 10 for t in tracks])
    assert 0.33 < speed.std() < 0.45
    lag1 = np.corrcoef(speed[:-1], speed[1:])[0, 1]
    assert 0.3 < lag1 < 0.7
    assert np.abs(np.concatenate(tracks)).max() < 3.0


def test_an_acceleration_jitter_is_smoother_than_a_wander() -> None:
    rng = np.random.default_rng(1)
    jitter = Jitter(std=3.0, correlation=0.7, decay_s=0.3, order=2)
    second = np.concatenate([np.diff(jitter.offsets(200, rng), 2) for _ in range(200)])
    assert np.corrcoef(second[:-1], second[1:])[0, 1] > 0.1
    wander = np.concatenate([np.diff(WANDER.offsets(200, rng), 2) for _ in range(200)])
    assert np.corrcoef(wander[:-1], wander[1:])[0, 1] < 0


def test_each_track_draws_its_own_offsets_of_its_own_length() -> None:
    vehicle = np.array([3, 3, 3, 7, 7, 9])
    out = track_offsets(vehicle, WANDER, np.random.default_rng(2))
    again = track_offsets(vehicle, WANDER, np.random.default_rng(2))
    assert out.shape == (6,) and np.array_equal(out, again)
    assert out[3] != out[0]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"std": -1.0, "correlation": 0.5, "decay_s": 1.0}, "std"),
        ({"std": 1.0, "correlation": 1.0, "decay_s": 1.0}, "correlation"),
        ({"std": 1.0, "correlation": 0.5, "decay_s": 0.0}, "decay_s"),
        ({"std": 1.0, "correlation": 0.5, "decay_s": 1.0, "order": 3}, "order"),
    ],
)
def test_a_jitter_out_of_range_is_named(kwargs: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        Jitter(**kwargs)


VARIED = dataclasses.replace(
    CONGESTED, vary=(("demand_main", 4000.0, 6000.0), ("car.accel", 1.0, 2.0))
)


def test_each_recording_draws_its_settings_from_its_seed() -> None:
    one, two = VARIED.for_seed(1), VARIED.for_seed(2)
    assert one == VARIED.for_seed(1) and one != two
    for s in (one, two):
        assert 4000.0 <= s.demand_main <= 6000.0 and 1.0 <= s.car.accel <= 2.0
        assert s.vary == () and s.truck == CONGESTED.truck and s.car.tau == CONGESTED.car.tau
    assert CONGESTED.for_seed(1) == CONGESTED


@pytest.mark.parametrize(
    "vary",
    [(("no_such_setting", 0.0, 1.0),), (("car.nothing", 0.0, 1.0),), (("bus.accel", 0.0, 1.0),),
     (("demand_main", 2.0, 1.0),)],
)  # fmt: skip
def test_a_randomised_setting_that_does_not_exist_or_has_no_range_is_named(vary: tuple) -> None:
    with pytest.raises(ConfigError, match="vary"):
        dataclasses.replace(CONGESTED, vary=vary)


def test_stop_and_go_spells_are_drawn_per_seed_inside_the_recording() -> None:
    assert wave_schedule(CONGESTED, 1) == []
    waves = dataclasses.replace(CONGESTED, wave_speed=1.0, wave_every_s=60.0, wave_length_s=10.0)
    spells = wave_schedule(waves, 1)
    assert spells == wave_schedule(waves, 1) != wave_schedule(waves, 2)
    end = waves.warmup_s + waves.duration_s
    assert 10 <= len(spells) <= 40 and all(0 < a < end for a, _ in spells)
    assert all(5.0 <= b - a <= 15.0 for a, b in spells)
    assert all(b1 <= a2 for (_, b1), (a2, _) in itertools.pairwise(spells))


def test_waves_need_a_bottleneck_and_a_spell_shorter_than_its_period() -> None:
    with pytest.raises(ConfigError, match="wave_speed"):
        dataclasses.replace(CONGESTED, bottleneck_speed=None, wave_speed=1.0)
    with pytest.raises(ConfigError, match="wave_every_s"):
        dataclasses.replace(CONGESTED, wave_speed=1.0, wave_every_s=10.0, wave_length_s=20.0)


def test_a_config_replaces_a_presets_settings_or_names_the_bad_one() -> None:
    from safecast.data.sumo import SUMODataModule

    data = SUMODataModule(
        scenario="congested",
        settings={"lateral_jitter": {"std": 0.4, "correlation": 0.5, "decay_s": 2.0},
                  "car": {"accel": 1.5}, "vary": [["demand_main", 4000, 5000]]},
    )  # fmt: skip
    assert data.simulation.lateral_jitter == Jitter(std=0.4, correlation=0.5, decay_s=2.0)
    assert data.simulation.car.accel == 1.5 and data.simulation.car.tau == CONGESTED.car.tau
    assert data.simulation.vary == (("demand_main", 4000, 5000),)
    with pytest.raises(ConfigError, match=r"data\.settings: scenario setting 'rush'"):
        SUMODataModule(settings={"rush": 1})
    with pytest.raises(ConfigError, match=r"'car'.*'nope'"):
        SUMODataModule(settings={"car": {"nope": 1.0}})
    with pytest.raises(ConfigError, match="decay_s"):
        SUMODataModule(settings={"lateral_jitter": {"std": 1, "correlation": 0.5, "decay_s": 0}})
