"""A callback that SIGKILLs its own process at a given training step (for the resume test)."""

from __future__ import annotations

import os
import signal

import lightning as L


class KillAtStep(L.Callback):
    """Kill the process (SIGKILL: no handler, no clean-up) before training step ``step`` —
    only in runs whose ``default_root_dir`` contains ``root_contains`` when that is given."""

    def __init__(self, step: int, root_contains: str = "") -> None:
        self.step = step
        self.root_contains = root_contains

    def on_train_batch_start(self, trainer: L.Trainer, *args: object) -> None:
        if trainer.global_step == self.step and self.root_contains in trainer.default_root_dir:
            os.kill(os.getpid(), signal.SIGKILL)
