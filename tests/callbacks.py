"""Callbacks the tests put into real ``fit`` runs through the CLI."""

from __future__ import annotations

import os
import signal

import lightning as L
import torch


class KillAtStep(L.Callback):
    """Kill the process (SIGKILL: no handler, no clean-up) before training step ``step`` —
    only in runs whose ``default_root_dir`` contains ``root_contains`` when that is given."""

    def __init__(self, step: int, root_contains: str = "") -> None:
        self.step = step
        self.root_contains = root_contains

    def on_train_batch_start(self, trainer: L.Trainer, *args: object) -> None:
        if trainer.global_step == self.step and self.root_contains in trainer.default_root_dir:
            os.kill(os.getpid(), signal.SIGKILL)


class SignalAtStep(L.Callback):
    """Send this process ``signal`` (default SIGTERM, as a scheduler does) before training step
    ``step``, once."""

    def __init__(self, step: int, signal: int = int(signal.SIGTERM)) -> None:
        self.step = step
        self.signal = signal

    def on_train_batch_start(self, trainer: L.Trainer, *args: object) -> None:
        if trainer.global_step == self.step:
            os.kill(os.getpid(), self.signal)


class WorseningMonitor(L.Callback):
    """Overwrite ``monitor`` with the epoch number after every validation, so no epoch after
    the first improves (runs before the ``ModelCheckpoint``s, which Lightning calls last)."""

    def __init__(self, monitor: str = "val/rmse_avg") -> None:
        self.monitor = monitor

    def on_validation_end(self, trainer: L.Trainer, *args: object) -> None:
        trainer.callback_metrics[self.monitor] = torch.tensor(float(trainer.current_epoch))
