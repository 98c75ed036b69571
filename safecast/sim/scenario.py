"""Every setting of a simulated recording, and the three presets (docs/design.md, "The SUMO
default").

``US101`` (the default) is ``CONGESTED`` calibrated to real US-101 tracks: six 7.5-minute
recordings, each with its own demand, bottleneck speed limit, stop-and-go
spells at the bottleneck and car-following parameters drawn from ``vary`` (domain
randomisation: one shared file cannot pin them down), and positions carrying a lateral wander
and a longitudinal jitter fitted to the real file's lateral speeds and second differences
(docs/experiments/sim2real.md, 2026-12-25, gives each step's effect).

``CONGESTED`` (the default until 0.5) is US-101-like: a 3-lane freeway with an on-ramp and a
150 m acceleration lane inside a 600 m recorded window and a downstream speed-limit bottleneck
whose stop-and-go waves travel back through the window. ``FREE_FLOW`` is highD-like: no
bottleneck, lighter demand, 20 % trucks, calmer drivers and no overtaking on the right.

``CONGESTED`` uses the documented settings with one change: cars' ``lcSpeedGainRight`` is 1.0
(SUMO's default 0.1 left about 0.35 lane changes per vehicle-km). Measured on seeds 1-3, 15 min each
(constant-velocity baseline, 3 s history, 5 s future, 5 Hz): RMSE 2.42-2.86 m at 3 s (mean 2.64,
US-101 2.98) and 6.03-7.12 m at 5 s (mean 6.58, US-101 6.46), 0.56-0.94 lane changes per
vehicle-km (US-101 0.91), median speed 12.8-13.8 m/s, median time headway 1.83 s. Lateral motion
during a lane change is SUMO's: linear over ``lanechange_duration`` s. Parameters the design leaves
open (truck speed factor and lane-change eagerness, lane width 12 ft, 65 mph limit) are chosen
here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from safecast.core.errors import ConfigError, require
from safecast.sim.jitter import Jitter


@dataclass(frozen=True)
class VehicleType:
    """SUMO vType parameters (Krauss car-following, LC2013 lane changing), SI units."""

    length: float
    width: float
    accel: float
    decel: float
    sigma: float
    tau: float
    speed_factor: str
    max_speed: float
    lc_speed_gain: float
    lc_keep_right: float
    lc_assertive: float
    lc_impatience: float
    lc_speed_gain_right: float = 0.1
    min_gap: float = 2.5


CAR = VehicleType(
    length=4.8,
    width=1.8,
    accel=2.0,
    decel=4.0,
    sigma=0.5,
    tau=1.2,
    speed_factor="normc(1.0,0.10,0.7,1.3)",
    max_speed=50.0,
    lc_speed_gain=2.0,
    lc_keep_right=0.3,
    lc_assertive=1.5,
    lc_impatience=0.5,
    lc_speed_gain_right=1.0,
)
TRUCK = VehicleType(
    length=12.0,
    width=2.5,
    accel=1.0,
    decel=3.5,
    sigma=0.5,
    tau=1.5,
    speed_factor="normc(1.0,0.05,0.9,1.1)",
    max_speed=25.0,
    lc_speed_gain=1.0,
    lc_keep_right=3.0,
    lc_assertive=1.0,
    lc_impatience=0.0,
)


@dataclass(frozen=True)
class Scenario:
    """One simulated recording setup; lengths in m, speeds in m/s, demand in veh/h.

    Geometry along travel: ``upstream_m`` of road, then the recorded window of ``window_m``
    (the ramp merges ``merge_m`` into it and its acceleration lane runs ``accel_lane_m``),
    then ``downstream_m`` of road and, unless ``bottleneck_speed`` is None, ``bottleneck_m``
    of the same lanes limited to ``bottleneck_speed``. ``noise_std_m`` adds Gaussian
    measurement noise to the written positions (0 = exact SUMO positions). Unless
    ``wave_speed`` is None, the bottleneck drops to ``wave_speed`` for spells of about
    ``wave_length_s`` starting about every ``wave_every_s`` (both uniform within ±50 %, drawn
    from the recording's seed): the stop-and-go waves they start travel back into the window.
    ``lateral_jitter``/``longitudinal_jitter`` add each track's correlated offsets
    (:mod:`safecast.sim.jitter`) to the written positions. ``vary`` randomises settings per
    recording (domain randomisation): each ``(name, low, high)`` draws the setting ``name`` (a
    field of the scenario, or ``car.<field>``/``truck.<field>`` of a vehicle type) uniformly
    from ``[low, high]`` with the recording's seed (:meth:`for_seed`).
    """

    name: str
    lanes: int = 3
    lane_width_m: float = 3.66
    upstream_m: float = 300.0
    window_m: float = 600.0
    merge_m: float = 100.0
    accel_lane_m: float = 150.0
    ramp_m: float = 200.0
    downstream_m: float = 100.0
    bottleneck_m: float = 500.0
    speed_limit: float = 29.06
    ramp_speed_limit: float = 20.0
    bottleneck_speed: float | None = 14.0
    demand_main: float = 6500.0
    demand_ramp: float = 300.0
    truck_share: float = 0.04
    car: VehicleType = CAR
    truck: VehicleType = TRUCK
    step_length: float = 0.1
    lanechange_duration: float = 3.0
    overtake_right: bool = True
    warmup_s: float = 300.0
    duration_s: float = 900.0
    seeds: tuple[int, ...] = field(default=(1, 2, 3))
    noise_std_m: float = 0.0
    wave_speed: float | None = None
    wave_every_s: float = 60.0
    wave_length_s: float = 15.0
    lateral_jitter: Jitter | None = None
    longitudinal_jitter: Jitter | None = None
    vary: tuple[tuple[str, float, float], ...] = ()

    def __post_init__(self) -> None:
        require(self.duration_s > 0, "duration_s", self.duration_s, "> 0 simulated seconds")
        require(self.warmup_s >= 0, "warmup_s", self.warmup_s, ">= 0 seconds")
        require(len(self.seeds) > 0, "seeds", self.seeds, "at least one seed")
        require(self.demand_main > 0, "demand_main", self.demand_main, "> 0 veh/h")
        require(self.demand_ramp >= 0, "demand_ramp", self.demand_ramp, ">= 0 veh/h")
        require(0 <= self.truck_share <= 1, "truck_share", self.truck_share, "in [0, 1]")
        require(self.noise_std_m >= 0, "noise_std_m", self.noise_std_m, ">= 0 m")
        require(self.lanes >= 1, "lanes", self.lanes, ">= 1")
        if self.wave_speed is not None:
            require(self.bottleneck_speed is not None, "wave_speed", self.wave_speed,
                    "None without a bottleneck (bottleneck_speed None)")  # fmt: skip
            require(self.wave_speed >= 0, "wave_speed", self.wave_speed, ">= 0 m/s")
            require(self.wave_every_s > self.wave_length_s > 0, "wave_every_s", self.wave_every_s,
                    "> wave_length_s > 0")  # fmt: skip
        if self.merge_m + self.accel_lane_m > self.window_m:
            raise ValueError("the acceleration lane must end inside the recorded window")
        steps = 0.1 / self.step_length
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError("step_length must divide the 0.1 s frame period")

        for name, low, high in self.vary:
            require(low <= high, f"vary {name}", (low, high), "low <= high")
            owner, _, attr = name.rpartition(".")
            target = getattr(self, owner) if owner in ("car", "truck") else self
            require(
                not owner or owner in ("car", "truck"), "vary", name, "a field, car.* or truck.*"
            )
            require(hasattr(target, attr), "vary", name, "a setting of the scenario")

    def for_seed(self, seed: int) -> Scenario:
        """The settings of the recording of ``seed``: each ``vary`` range drawn, ``vary`` empty."""
        rng = np.random.default_rng([seed, 52])
        top: dict[str, object] = {"vary": ()}
        types: dict[str, dict[str, float]] = {"car": {}, "truck": {}}
        for name, low, high in self.vary:
            owner, _, attr = name.rpartition(".")
            (types[owner] if owner else top)[attr] = float(rng.uniform(low, high))
        for owner, values in types.items():
            if values:
                top[owner] = replace(getattr(self, owner), **values)
        return replace(self, **top)

    def with_settings(self, settings: Mapping[str, Any]) -> Scenario:
        """This scenario with ``settings`` replacing fields: ``car``/``truck`` a mapping of
        :class:`VehicleType` fields, a jitter a mapping of :class:`Jitter` fields (or None),
        ``vary`` a list of ``[name, low, high]``, ``seeds`` a list; anything else as is."""
        names = [f.name for f in fields(self)]
        changes: dict[str, Any] = {}
        for name, value in settings.items():
            if name not in names:
                raise ConfigError(f"scenario setting {name!r}: not a field of the scenario "
                                  f"({', '.join(names)})")  # fmt: skip
            try:
                if name in ("car", "truck"):
                    value = replace(getattr(self, name), **value)
                elif name.endswith("_jitter") and value is not None:
                    value = Jitter(**value)
                elif name == "vary":
                    value = tuple(map(tuple, value))
                elif name == "seeds":
                    value = tuple(value)
            except TypeError as error:
                raise ConfigError(f"scenario setting {name!r}: {error}") from None
            changes[name] = value
        return replace(self, **changes)

    @property
    def steps_per_frame(self) -> int:
        """Simulation steps between two 10 Hz frames."""
        return round(0.1 / self.step_length)


CONGESTED = Scenario(name="congested")
US101 = replace(
    CONGESTED,
    name="us101",
    seeds=(1, 2, 3, 4, 5, 6),
    duration_s=450.0,
    wave_speed=2.0,
    lateral_jitter=Jitter(std=0.4, correlation=0.55, decay_s=2.0),
    longitudinal_jitter=Jitter(std=3.0, correlation=0.7, decay_s=0.3, order=2),
    vary=(
        ("demand_main", 3500.0, 6500.0),
        ("bottleneck_speed", 10.0, 18.0),
        ("wave_speed", 1.0, 8.0),
        ("wave_every_s", 90.0, 200.0),
        ("wave_length_s", 8.0, 20.0),
        ("car.accel", 1.0, 2.0),
        ("car.decel", 2.5, 4.5),
        ("car.sigma", 0.3, 0.8),
        ("car.tau", 1.0, 1.6),
    ),
)
FREE_FLOW = Scenario(
    name="free_flow",
    speed_limit=33.33,
    bottleneck_speed=None,
    downstream_m=300.0,
    demand_main=4000.0,
    demand_ramp=400.0,
    truck_share=0.20,
    car=replace(CAR, sigma=0.3),
    truck=replace(TRUCK, sigma=0.3),
    overtake_right=False,
)
PRESETS = {s.name: s for s in (US101, CONGESTED, FREE_FLOW)}


def preset(name: str, settings: Mapping[str, Any] | None = None, **chosen: Any) -> Scenario:
    """The preset ``name`` with ``settings`` replacing its fields (:meth:`Scenario.with_settings`),
    then each of ``chosen`` that is not None (an option left unset keeps the preset's)."""
    if name not in PRESETS:
        raise ConfigError(f"scenario {name!r}: choose one of {sorted(PRESETS)}")
    given = {k: v for k, v in chosen.items() if v is not None}
    return PRESETS[name].with_settings({**(settings or {}), **given})
