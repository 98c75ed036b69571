"""The networks the LightningModule can train, by name: SafeCast (and SafeCast-small, its
``variant``) and the CS-LSTM baseline. Each takes a batch (``safecast.core.contract``) and
returns the decoder's output layout (``safecast.nn.decoder``)."""

from __future__ import annotations

from dataclasses import replace
from typing import Literal, get_args

from torch import nn

from safecast.core.errors import ConfigError
from safecast.models.cslstm import CSLSTM, CSLSTMConfig
from safecast.models.safecast import SafeCast, SafeCastConfig

Network = Literal["safecast", "cslstm"]
NETWORKS: tuple[str, ...] = get_args(Network)


def build_network(
    network: str, model: SafeCastConfig, cslstm: CSLSTMConfig | None = None
) -> nn.Module:
    """The ``network``. CS-LSTM takes its time base (``t_f``, ``dt``) from ``model``; a
    non-default value in ``cslstm`` that differs from it is an error naming both."""
    if network == "safecast":
        return SafeCast(model)
    if network == "cslstm":
        config = cslstm or CSLSTMConfig()
        default = CSLSTMConfig()
        for name in ("t_f", "dt"):
            ours, theirs = getattr(config, name), getattr(model, name)
            if ours not in (theirs, getattr(default, name)):
                raise ConfigError(
                    f"model.cslstm.{name} = {ours} contradicts model.model.{name} = {theirs}"
                )
        return CSLSTM(replace(config, t_f=model.t_f, dt=model.dt))
    raise ConfigError(f"model.network = {network!r} is not allowed: expected one of {NETWORKS}")
