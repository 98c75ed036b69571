"""A ``SafeCastModule`` rebuilt from a checkpoint, as ``test`` scores it: what ``export``,
``figures``, ``ensemble`` and ``compare`` load."""

from __future__ import annotations

from typing import Any

from lightning.pytorch.cli import instantiate_module

from safecast.training.checkpoints import read_checkpoint
from safecast.training.module import SafeCastModule


def load_module(path: str, **overrides: Any) -> SafeCastModule:
    """The ``SafeCastModule`` of the checkpoint ``path`` (an 0.3/0.4 one in today's layout) in
    eval mode, on the CPU: rebuilt from its hyper-parameters (``overrides``, e.g. another
    ``evaluation``, replacing theirs), which it keeps as its own, and its weights loaded; a file
    that is not a Lightning checkpoint is a ``ConfigError``."""
    checkpoint = read_checkpoint(path, "checkpoint")
    saved = checkpoint.get("hyper_parameters") or {}
    hparams = {key: value for key, value in saved.items() if not key.startswith("_")}
    hparams.update(overrides)
    module = instantiate_module(SafeCastModule, hparams)
    module.save_hyperparameters(hparams)  # the specs, not the callables built from them
    module.on_load_checkpoint(checkpoint)
    module.load_state_dict(checkpoint["state_dict"])
    return module.eval()
