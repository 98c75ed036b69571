"""MoCAD (Macao Connected and Autonomous Driving) DataModule over CS-LSTM/HLTP ``.mat`` files."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

from safecast.data import cslstm_mat
from safecast.data.datamodule import TrajectoryDataModule
from safecast.data.samples import SampleSet, WindowConfig

MOCAD_RATE_HZ = 10.0


class MoCADDataModule(TrajectoryDataModule):
    """MoCAD trajectories in the STDAN/HLTP ``.mat`` layout its authors' loaders read.

    MoCAD is not public; its release (an L5 autonomous bus on the Macao campus and urban roads)
    is loaded by the authors' code through the same ``traj``/``tracks`` layout as NGSIM
    (``traj``: dsId, vehId, frame, x, y, v, a, lane, class, lat, lon, 39 grid ids; ``tracks``:
    frame, x, y, v, a, lane, class, ...; 10 Hz), so it is read by
    :func:`safecast.data.cslstm_mat.read_samples` with the NGSIM windows (3 s / 5 s at 5 Hz).

    ``scale`` multiplies every length on disk into metres. The default 1.0 assumes metres: the
    data come from the bus's own sensors, unlike NGSIM's feet, and nothing published says
    otherwise; set ``scale=0.3048`` for files in feet. MoCAD is *urban* and Macao drives on the
    left: the RSS parameters (reaction time, margins, accelerations) are the model's business and
    must not be the highway ones. Class codes are mapped as NGSIM's (1 motorcycle, 2 car,
    3 truck). Splits follow the file name (``Train*``/``Val*``/``Test*``) as the authors' split
    files do; other files are split 70/10/20 by vehicle id.
    """

    reader_name = "mocad"
    file_patterns = ("*.mat",)
    file_kind = "MoCAD .mat files (CS-LSTM/HLTP layout)"

    def __init__(
        self,
        scale: float = 1.0,
        rate_hz: float = MOCAD_RATE_HZ,
        window: WindowConfig | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(window=window, **kwargs)
        self.scale = scale
        self.rate_hz = self.raw_rate_hz = rate_hz

    def cache_settings(self, path: Path) -> dict[str, object]:
        return {"window": asdict(self.window), "scale": self.scale, "rate_hz": self.rate_hz}

    def build_file(self, path: Path) -> tuple[list[SampleSet], dict[str, object]]:
        return cslstm_mat.read_samples(path, self.window, scale=self.scale, rate_hz=self.rate_hz)
