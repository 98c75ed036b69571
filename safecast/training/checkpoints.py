"""Networks read from other runs' checkpoints (fine-tuning, ensemble members, the guards of the
command line): every checkpoint is read through :func:`read_checkpoint`, so an 0.3/0.4 one is
in today's layout (``training.migration``) wherever it is read."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

from torch import nn

from safecast.core.errors import ConfigError
from safecast.core.io import check_checkpoint
from safecast.training.migration import migrate


def read_checkpoint(path: str | Path, option: str) -> dict[str, Any]:
    """The Lightning checkpoint at ``path`` (``check_checkpoint``: a missing or foreign file is a
    ``ConfigError`` naming ``option``) in today's layout."""
    return migrate(check_checkpoint(path, option))


def network_spec(net: nn.Module) -> dict[str, Any]:
    """``net`` as the command line gives it (``model.net``): its class and its ``config``, a
    dataclass with the time base ``t_f`` and ``dt`` (else a ``ConfigError`` naming the class)."""
    kind = type(net)
    config = getattr(net, "config", None)
    if not (is_dataclass(config) and hasattr(config, "t_f") and hasattr(config, "dt")):
        raise ConfigError(
            f"model.net: {kind.__name__} has no config dataclass with t_f and dt (a network takes "
            "its settings as one, the time base linked from the data: docs/design.md)"
        )
    return {
        "class_path": f"{kind.__module__}.{kind.__qualname__}",
        "init_args": {"config": asdict(net.config)},
    }


def recorded_network(hparams: Mapping[str, Any]) -> dict[str, Any] | None:
    """The network spec module hyper-parameters record, as plain JSON values (None when they
    record none: a checkpoint written by hand)."""
    spec = hparams.get("net")
    return json.loads(json.dumps(spec, default=str)) if isinstance(spec, Mapping) else None


def check_same_network(
    path: str, option: str, theirs: Mapping[str, Any], ours: Mapping[str, Any]
) -> None:
    """``ConfigError`` naming the first setting of the network (its class, then its config: the
    time base included) on which the checkpoint ``path`` (hyper-parameters ``theirs``) differs
    from the module it joins (``ours``); a side that records no network is not compared."""
    mine, other = recorded_network(ours), recorded_network(theirs)
    if mine is None or other is None:
        return
    key, here, there = "net.class_path", mine.get("class_path"), other.get("class_path")
    if here == there:
        config, given = mine["init_args"]["config"], other["init_args"]["config"]
        names = sorted(k for k in config if config[k] != given.get(k))
        if not names:
            return
        key, here, there = f"net.init_args.config.{names[0]}", config[names[0]], given.get(names[0])
    raise ConfigError(
        f"{option}: {path} holds a different network ({key} = {there!r} there, {here!r} here): "
        "an ensemble averages runs of one network on one time base"
    )


def check_time_base(
    path: str, option: str, checkpoint: Mapping[str, Any], net: nn.Module,
    hint: str = "give a checkpoint trained on this data's time base",
) -> None:  # fmt: skip
    """The network the checkpoint ``path`` records must be on ``net``'s time base (``t_f``
    future steps of ``dt`` s: the data's, which the command line links into it); another is a
    ``ConfigError`` naming both, then ``hint``."""
    spec = recorded_network(checkpoint.get("hyper_parameters") or {})
    if spec is None:
        return
    config = spec["init_args"]["config"]
    theirs, ours = (config.get("t_f"), config.get("dt")), (net.config.t_f, net.config.dt)
    if theirs[0] != ours[0] or abs(float(theirs[1]) - float(ours[1])) > 1e-9:
        raise ConfigError(
            f"{option} {path} forecasts {theirs[0]} steps of {theirs[1]:g} s, the data "
            f"{ours[0]} steps of {ours[1]:g} s; {hint}"
        )


def network_digests(path: str, option: str) -> list[str]:
    """A digest of the weights of each network the checkpoint ``path`` holds (its own, then
    each embedded ensemble member's ``members.<k>``)."""
    state = read_checkpoint(path, option)["state_dict"]
    groups: dict[str, list[str]] = {}
    for key in sorted(state):
        parts = key.split(".")
        if parts[0] in ("net", "members"):
            groups.setdefault(".".join(parts[: 1 if parts[0] == "net" else 2]), []).append(key)
    digests = []
    for group, keys in groups.items():
        sha = hashlib.sha256()
        for key in keys:
            sha.update(key.removeprefix(group).encode())
            sha.update(state[key].detach().cpu().contiguous().numpy().tobytes())
        digests.append(sha.hexdigest())
    return digests


def distinct_checkpoints(paths: Sequence[str], option: str) -> None:
    """``ConfigError`` when two networks among the checkpoints ``paths`` (and the ensemble
    members they hold) have the same weights: one run twice in an ensemble."""
    seen: dict[str, str] = {}
    for path in paths:
        if not Path(path).is_file():
            continue
        for digest in network_digests(path, option):
            if digest in seen:
                twice = path if seen[digest] == path else f"{path} and {seen[digest]}"
                raise ConfigError(
                    f"{option}: {twice} hold the same network (the same weights): an ensemble "
                    "averages different runs"
                )
            seen[digest] = path


def load_network(
    path: str, option: str, net: nn.Module, like: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """Load into ``net`` the network weights (its RSS limits included) of the checkpoint
    ``path`` and return the checkpoint — the one place a network is read from another run's
    checkpoint (fine-tuning, ensemble members, ``guf-gradient``): it must be on ``net``'s time
    base (:func:`check_time_base`), and with ``like`` (the joining module's hyper-parameters)
    the same network (:func:`check_same_network`); a strict state dict, so a missing file or a
    different network is a ``ConfigError`` naming ``option`` and the file."""
    checkpoint = read_checkpoint(path, option)
    if like is not None:
        check_same_network(path, option, checkpoint.get("hyper_parameters") or {}, like)
    check_time_base(path, option, checkpoint, net)
    state = {k[4:]: v for k, v in checkpoint["state_dict"].items() if k.startswith("net.")}
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as error:
        wrong = "; ".join(line.strip() for line in str(error).splitlines()[1:3])
        raise ConfigError(
            f"{option}: {path} holds a different network than model.net configures ({wrong}); "
            "give the same model.net settings as the run that wrote it"
        ) from None
    return checkpoint
