"""Lightning callbacks of the framework: the CLI adds :class:`InterruptReport` to every ``fit``;
``experiments/base.yaml`` configures :class:`GUFNoiseLog`."""

from __future__ import annotations

from pathlib import Path

import lightning as L
from lightning.pytorch.callbacks import (
    Callback,
    ModelCheckpoint,
)
from lightning.pytorch.trainer.states import TrainerFn
from lightning.pytorch.utilities import rank_zero_warn
from lightning.pytorch.utilities.exceptions import SIGTERMException

from safecast.models.safecast import guf_blocks
from safecast.training.last_checkpoint import newest_last


class InterruptReport(Callback):
    """Says what a SIGTERM (a scheduler's pre-emption, ``kill``) or Ctrl-C cost a ``fit``:
    Lightning stops after the current batch without saving it, so the epoch in progress is lost
    and the last finished epoch's ``last.ckpt`` is where ``--ckpt_path last`` resumes."""

    def on_exception(
        self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException
    ) -> None:
        signals = {SIGTERMException: "SIGTERM", KeyboardInterrupt: "Ctrl-C (SIGINT)"}
        name = next((n for kind, n in signals.items() if isinstance(exception, kind)), None)
        if name is None or trainer.state.fn != TrainerFn.FITTING:
            return
        folders = [
            Path(cb.dirpath)
            for cb in trainer.checkpoint_callbacks
            if isinstance(cb, ModelCheckpoint) and cb.dirpath
        ]
        last = newest_last(folders)
        where = (
            f"{last} holds the last finished epoch; resume with --ckpt_path last"
            if last
            else "no last.ckpt was written yet: --ckpt_path last starts over"
        )
        rank_zero_warn(
            f"{name} at epoch {trainer.current_epoch}, step {trainer.global_step}: that epoch's "
            f"progress is lost; {where}"
        )


class GUFNoiseLog(Callback):
    """Logs the learned GUF noise (paper Eq. GUF) at the end of every training epoch:
    ``guf/<module>/sigma_<feature>`` per input feature and ``guf/<module>/mu``, for every GAT
    with noise (none for ablation F or CS-LSTM) — so the loggers' curves show how σ moves."""

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        values = {}
        for name, guf, features in guf_blocks(pl_module.net):
            block = name.split()[0]
            values[f"guf/{block}/mu"] = float(guf.mu.detach())
            for feature, sigma in zip(features, guf.sigma.detach().tolist(), strict=True):
                values[f"guf/{block}/sigma_{feature.replace(' ', '_')}"] = sigma
        if values:
            pl_module.log_dict(values)
