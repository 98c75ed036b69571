"""Checkpoints of safecast 0.3 and 0.4 in today's layout: read, they test, predict, fine-tune and
join ensembles as they did; only resuming their fit is refused (:func:`legacy_options` names
what moved).

0.3/0.4 built the network from ``model.network`` (``"safecast"`` or ``"cslstm"``), the sibling
configs ``model.model`` (SafeCast's, with ``t_f``, ``dt`` and the base ``rss``) and
``model.cslstm``, and the time base ``model.rate_hz``; Adam's ``model.lr`` and the cosine
schedule's ``model.restart_epochs`` were fixed inside the module; the network's RSS limits were
its buffer ``net.rss`` (before that, ``rss_params`` beside the state dict). Today the network is
injected (``model.net``), the optimizer and the schedule are callables (``model.optimizer``,
``model.scheduler``), the base RSS parameters are ``model.rss`` and the run's limits are the
module's ``rss`` (``rss.values``; the network reads the same object: ``net.rss.values``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, is_dataclass
from typing import Any

import torch

from safecast.safety.params import RSSParams

MOVED = {
    "model": "model.net.init_args.config (the data links t_f and dt; rss moved to model.rss)",
    "network": "model.net (its class_path)",
    "cslstm": "model.net.init_args.config (with model.net safecast.models.cslstm.CSLSTM)",
    "lr": "model.optimizer.init_args.lr",
    "restart_epochs": "model.scheduler.init_args.T_0",
    "rate_hz": "the data (linked into model.net.init_args.config.dt)",
}
"""The 0.4 options of ``SafeCastModule`` that moved in 0.5.0, and where they are now."""
NETWORKS = {
    "safecast": "safecast.models.safecast.SafeCast",
    "cslstm": "safecast.models.cslstm.CSLSTM",
}
"""0.4's ``model.network`` names and the class each stands for."""
OPTIMIZER = "torch.optim.Adam"
SCHEDULER = "torch.optim.lr_scheduler.CosineAnnealingWarmRestarts"
"""What 0.4 fixed inside the module (Adam at ``lr``, cosine restarts every ``restart_epochs``)."""


def moved_to(option: str) -> str | None:
    """Where the 0.4 option ``option`` (dotted, ``model.model.ablation``) is in 0.5.0, or None
    when it did not move."""
    parts = option.split(".")
    if len(parts) < 2 or parts[0] != "model" or parts[1] not in MOVED:
        return None
    name, rest = parts[1], ".".join(parts[2:])
    if name == "model" and rest.split(".")[0] in ("t_f", "dt"):
        return "the data's time base (window.fut_len, frame rate / window.step), linked"
    if name == "model" and rest.split(".")[0] == "rss":
        return f"model.{rest}"
    if name in ("model", "cslstm") and rest:
        where = f"model.net.init_args.config.{rest}"
        return where + (" with model.net safecast.models.cslstm.CSLSTM" if name == "cslstm" else "")
    return MOVED[name]


def legacy_options(hparams: Mapping[str, Any]) -> list[str]:
    """The 0.4 options (``model.<name>``) that the hyper-parameters ``hparams`` hold, by the
    order of :data:`MOVED`; empty for today's layout."""
    if "net" in hparams:
        return []
    return [f"model.{name}" for name in MOVED if name in hparams]


def migrate(checkpoint: dict[str, Any]) -> dict[str, Any]:
    """``checkpoint`` (loaded, changed in place) in today's layout: its hyper-parameters
    (:func:`migrate_hparams`) and its state dict (:func:`migrate_state`); today's checkpoints
    are left as they are."""
    hparams = checkpoint.get("hyper_parameters")
    base = None
    if isinstance(hparams, Mapping) and legacy_options(hparams):
        checkpoint["hyper_parameters"] = migrate_hparams(hparams)
        base = checkpoint["hyper_parameters"].get("rss")
    migrate_state(checkpoint, RSSParams.from_dict(base) if base else RSSParams.highway())
    return checkpoint


def migrate_hparams(old: Mapping[str, Any]) -> dict[str, Any]:
    """0.4's module hyper-parameters as today's: the network spec built as 0.4 built it
    (``dt = 1 / rate_hz``; CS-LSTM's time base from ``model.model``), Adam at ``lr``, cosine
    restarts every ``restart_epochs`` (at least 1), and ``model.model.rss`` as ``rss``."""
    model = _as_dict(old.get("model"))
    base = model.pop("rss", None)
    dt = 1.0 / float(old.get("rate_hz", 5.0))
    network = old.get("network") or "safecast"
    if network == "cslstm":
        config = {**_as_dict(old.get("cslstm")), "t_f": model.get("t_f", 25), "dt": dt}
    else:
        config = {**model, "dt": dt}
    new = {key: value for key, value in old.items() if key not in MOVED}
    new["net"] = {"class_path": NETWORKS[network], "init_args": {"config": config}}
    new["optimizer"] = {"class_path": OPTIMIZER, "init_args": {"lr": float(old.get("lr", 1e-3))}}
    restart = max(1, int(old.get("restart_epochs", 5)))
    new["scheduler"] = {"class_path": SCHEDULER, "init_args": {"T_0": restart}}
    if base is not None:
        new["rss"] = _as_dict(base)
    return new


def migrate_state(checkpoint: dict[str, Any], base: RSSParams) -> None:
    """The RSS limits of a 0.4 state dict as today's: every network's buffer ``<net>.rss``
    becomes ``<net>.rss.values`` (``rss_params`` beside the state dict, of the layout before
    it, becomes ``net.rss.values``), and the run's ``rss.values`` is the network's (a network
    without RSS, CS-LSTM, held none: ``base``, the configured parameters)."""
    state = checkpoint["state_dict"]
    if "rss_params" in checkpoint and not any(key.startswith("net.rss") for key in state):
        values = RSSParams.from_dict(checkpoint["rss_params"]).to_tuple()
        state["net.rss"] = torch.tensor(values, dtype=torch.float64)
    for key in [k for k in state if k.endswith(".rss") and k.split(".")[0] in ("net", "members")]:
        state[f"{key}.values"] = state.pop(key)
    if "rss.values" not in state:
        fallback = torch.tensor(base.to_tuple(), dtype=torch.float64)
        state["rss.values"] = state.get("net.rss.values", fallback).clone()


def _as_dict(value: Any) -> dict[str, Any]:
    """A saved config (a mapping, a dataclass or None) as a plain dict."""
    if value is None:
        return {}
    return asdict(value) if is_dataclass(value) else dict(value)
