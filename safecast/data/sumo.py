"""The built-in default dataset: SUMO-simulated recordings read as NGSIM raw files."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from safecast.core.errors import ConfigError
from safecast.data.ngsim import NGSIMDataModule
from safecast.data.samples import WindowConfig


class SUMODataModule(NGSIMDataModule):
    """The built-in default: SUMO recordings written as NGSIM raw files, read by the NGSIM path.

    ``prepare_data`` runs the simulation once (cached by its settings) and then preprocesses;
    the simulator is imported only then.
    ``scenario`` is a preset of :mod:`safecast.sim` ("congested", US-101-like, or "free_flow");
    ``seeds`` one recording each, ``duration_s`` simulated seconds recorded per seed.
    """

    def __init__(
        self,
        scenario: str = "congested",
        seeds: Sequence[int] = (1, 2, 3),
        duration_s: float = 900.0,
        warmup_s: float | None = None,
        progress: bool = True,
        window: WindowConfig | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(paths=(), window=window, **kwargs)
        self.scenario = scenario
        self.seeds = tuple(seeds)
        self.duration_s = duration_s
        self.warmup_s = warmup_s
        self.progress = progress
        from safecast.sim import PRESETS

        if scenario not in PRESETS:
            raise ConfigError(f"data.scenario {scenario!r}: choose one of {sorted(PRESETS)}")

    def source_files(self) -> list[Path]:
        if not self.paths:
            from safecast.sim import PRESETS, simulate

            scenario = replace(
                PRESETS[self.scenario], seeds=self.seeds, duration_s=self.duration_s,
                **({} if self.warmup_s is None else {"warmup_s": self.warmup_s}),
            )  # fmt: skip
            out_dir = self.cache_dir / "sumo" if self.cache_dir else None
            self.paths = [str(p) for p in simulate(scenario, out_dir, progress=self.progress)]
        return super().source_files()
