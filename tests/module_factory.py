"""LightningModules built in Python as the command line builds them from ``model.net``."""

from __future__ import annotations

from typing import Any

from safecast.models.cslstm import CSLSTM, CSLSTMConfig
from safecast.models.safecast import SafeCast, SafeCastConfig
from safecast.training.module import SafeCastModule


def safecast_module(config: SafeCastConfig | None = None, **options: Any) -> SafeCastModule:
    """A ``SafeCastModule`` around ``SafeCast(config)`` (the default config without one)."""
    return SafeCastModule(SafeCast(config or SafeCastConfig()), **options)


def cslstm_module(**options: Any) -> SafeCastModule:
    """A ``SafeCastModule`` around CS-LSTM of the published sizes."""
    return SafeCastModule(CSLSTM(CSLSTMConfig()), **options)
