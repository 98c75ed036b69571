"""One checkpoint that tests as an ensemble of independently trained runs of one network (the
evaluation protocol's ensemble members, e.g. fine-tuning seeds of the sim-to-real step), holding
every member's weights: it needs no other file."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import torch

from safecast.core.io import atomic_path, is_checkpoint_file
from safecast.evaluation.protocol import Evaluation
from safecast.training.checkpoints import check_same_network, distinct_checkpoints, read_checkpoint
from safecast.training.fingerprint import stored_fingerprint
from safecast.training.loading import load_module

KEPT = ("state_dict", "hyper_parameters", "pytorch-lightning_version", "epoch", "global_step")
"""What an ensemble checkpoint keeps of its first run's (besides that run's fingerprint): the
weights and what rebuilds and labels the module, not the training state (optimizer, schedule,
loops), since an ensemble is tested, never trained on."""


MARK = "safecast_weights_only"
"""The key that marks a checkpoint :func:`write_ensemble` wrote."""


def write_ensemble(first: str, members: Sequence[str], out: Path) -> Path:
    """``first``'s checkpoint, weights only, with the weights of ``members`` beside its own
    (``members.<k>``, ``ensemble_size`` in its hyper-parameters; none: the one network):
    ``safecast test``/``predict``/``figures`` on ``out`` average the forecasts of all its
    networks. Each member must be another run (other
    content) of the same network on the same time base (a ``ConfigError`` names the one that is
    not). Its run fingerprint records what every network trained on (the seen-data guard reads
    it)."""
    distinct_checkpoints([first, *members], "safecast ensemble")
    checkpoint = read_checkpoint(first, "--ckpt_path")
    hparams = checkpoint["hyper_parameters"]
    for member in members:  # named as this command's option, before the module loads them
        theirs = read_checkpoint(member, "--members").get("hyper_parameters") or {}
        check_same_network(member, "--members", theirs, hparams)
    stored = Evaluation.of(hparams.get("evaluation"))
    evaluation = replace(stored, ensemble_members=(*stored.ensemble_members, *map(str, members)))
    module = load_module(first, evaluation=evaluation.to_dict())
    kept = {key: checkpoint[key] for key in KEPT if key in checkpoint}
    kept["state_dict"] = module.state_dict()
    kept[MARK] = True
    kept["hyper_parameters"] = hparams | {
        "evaluation": replace(stored, ensemble_members=()).to_dict(),
        "ensemble_size": len(module.members),
    }
    if (fingerprint := stored_fingerprint(checkpoint)) is not None:
        theirs = [stored_fingerprint(read_checkpoint(m, "--members")) or {} for m in members]
        held = [*fingerprint.get("members", []), *theirs]
        kept["callbacks"] = {"RunFingerprint": fingerprint | {"members": held}}
    with atomic_path(out) as tmp:
        torch.save(kept, tmp)
    return out


def is_ensemble_checkpoint(path: Path) -> bool:
    """Whether ``path`` is a checkpoint :func:`write_ensemble` wrote, which a later ``safecast
    ensemble --out`` may replace."""
    if not is_checkpoint_file(path):
        return False
    checkpoint = torch.load(path, map_location="cpu", weights_only=False)
    return checkpoint.get(MARK) is True
