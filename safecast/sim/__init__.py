"""The SUMO-simulated default dataset, written as NGSIM raw trajectory files."""

from safecast.sim.run import default_cache_dir, scenario_dir, simulate
from safecast.sim.scenario import (
    CONGESTED,
    FREE_FLOW,
    PRESETS,
    US101,
    Scenario,
    VehicleType,
    preset,
)

__all__ = [
    "CONGESTED",
    "FREE_FLOW",
    "PRESETS",
    "US101",
    "Scenario",
    "VehicleType",
    "default_cache_dir",
    "preset",
    "scenario_dir",
    "simulate",
]
