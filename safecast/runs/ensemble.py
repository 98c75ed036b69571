"""One checkpoint that tests as an ensemble of independently trained runs of one network (the
evaluation protocol's ``ensemble_members``, e.g. fine-tuning seeds of the sim-to-real step)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import torch

from safecast.core.io import atomic_path, check_checkpoint, is_checkpoint_file
from safecast.evaluation.protocol import Evaluation
from safecast.training.module import SafeCastModule, distinct_checkpoints


def write_ensemble(first: str, members: Sequence[str], out: Path) -> Path:
    """``first``'s checkpoint with ``model.evaluation.ensemble_members`` set to ``members`` and
    their weights in its state dict: ``safecast test``/``predict``/``figures`` on ``out``
    average the forecasts of all ``1 + len(members)`` networks (the members' files are read
    again when the checkpoint is loaded, so they stay where they are). Each member must be
    another run (other content) of the same network on the same time base (a ``ConfigError``
    names the one that is not)."""
    distinct_checkpoints([first, *members], "safecast ensemble")
    checkpoint = check_checkpoint(first, "--ckpt_path")
    stored = Evaluation.of(checkpoint["hyper_parameters"].get("evaluation"))
    evaluation = replace(stored, ensemble_members=tuple(str(m) for m in members))
    module = SafeCastModule.load_from_checkpoint(first, map_location="cpu", evaluation=evaluation)
    checkpoint["state_dict"] = module.state_dict()
    checkpoint["hyper_parameters"]["evaluation"] = evaluation.to_dict()
    with atomic_path(out) as tmp:
        torch.save(checkpoint, tmp)
    return out


def is_ensemble_checkpoint(path: Path) -> bool:
    """Whether ``path`` is a checkpoint :func:`write_ensemble` wrote (one with ensemble
    members), which a later ``safecast ensemble --out`` may replace."""
    if not is_checkpoint_file(path):
        return False
    checkpoint = torch.load(path, map_location="cpu", weights_only=False)
    evaluation = (checkpoint.get("hyper_parameters") or {}).get("evaluation") or {}
    return bool(evaluation.get("ensemble_members"))
