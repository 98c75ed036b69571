"""The built-in default dataset: SUMO-simulated recordings read as NGSIM raw files."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from safecast.core.errors import ConfigError
from safecast.data.ngsim import NGSIMDataModule
from safecast.data.samples import WindowConfig


class SUMODataModule(NGSIMDataModule):
    """The built-in default: SUMO recordings written as NGSIM raw files, read by the NGSIM path.

    ``prepare_data`` runs the simulation once (cached by its settings) and then preprocesses;
    the simulator is imported only then.
    ``scenario`` is a preset of :mod:`safecast.sim` ("us101", calibrated to real US-101 tracks;
    "congested", the default until 0.5; or "free_flow", highD-like); ``seeds`` one recording
    each, ``duration_s`` simulated seconds recorded per seed (None: the preset's); ``settings``
    replaces further settings of the preset (:meth:`safecast.sim.Scenario.with_settings`, e.g.
    ``{lateral_jitter: null}``). ``self.simulation`` is the scenario it simulates.
    """

    def __init__(
        self,
        scenario: str = "us101",
        seeds: Sequence[int] | None = None,
        duration_s: float | None = None,
        warmup_s: float | None = None,
        settings: dict[str, Any] | None = None,
        progress: bool = True,
        window: WindowConfig | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(paths=(), window=window, **kwargs)
        self.progress = progress
        from safecast.sim import PRESETS, preset

        if scenario not in PRESETS:
            raise ConfigError(f"data.scenario {scenario!r}: choose one of {sorted(PRESETS)}")
        try:
            self.simulation = preset(
                scenario, settings, seeds=seeds, duration_s=duration_s, warmup_s=warmup_s
            )
        except ConfigError as error:
            raise ConfigError(f"data.settings: {error}") from None

    def source_files(self) -> list[Path]:
        if not self.paths:
            from safecast.sim import simulate

            out_dir = self.cache_dir / "sumo" if self.cache_dir else None
            self.paths = [str(p) for p in simulate(self.simulation, out_dir, self.progress)]
        return super().source_files()
