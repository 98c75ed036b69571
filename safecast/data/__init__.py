"""Dataset readers, the shared sample contract and LightningDataModules.

The DataModules are imported on first use (``from safecast.data import NGSIMDataModule``), so
importing a light module of this package (``safecast.core.contract``, as the network does)
loads neither Lightning, pandas, h5py nor the simulator.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ApolloScapeDataModule": "safecast.data.apolloscape",
    "HighDDataModule": "safecast.data.highd",
    "MoCADDataModule": "safecast.data.mocad",
    "NGSIMDataModule": "safecast.data.ngsim",
    "SUMODataModule": "safecast.data.sumo",
    "TrajectoryDataModule": "safecast.data.datamodule",
    "WindowConfig": "safecast.data.samples",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'safecast.data' has no attribute {name!r}")
