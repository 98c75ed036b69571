"""Lightning callbacks the framework adds itself (``SafeCastModule.configure_callbacks``; the
CLI adds :class:`InterruptReport` to every ``fit``)."""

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

from safecast.data.accelerations import training_accelerations
from safecast.models.safecast import guf_blocks
from safecast.safety.params import estimate_rss_params
from safecast.training.last_checkpoint import newest_last
from safecast.training.notes import note


class RSSEstimation(Callback):
    """The paper's data-driven RSS parameters as model state.

    ``setup("fit")`` estimates the acceleration limits from the training split
    (``estimate_rss_params``, a pure function of its accelerations) into the network's ``rss``
    buffer — except when fine-tuning (``model.init_checkpoint``: that checkpoint's values are
    kept). A resumed run's checkpoint then restores its own buffer. ``on_fit_start``, after any
    restore and before the loggers write ``hparams.yaml``, makes the saved hyper-parameters (and
    so ``hparams.yaml`` and every checkpoint's) show the values the network uses, and prints them.
    """

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        if stage != "fit" or pl_module.rss is None or pl_module.hparams.init_checkpoint:
            return
        dm = trainer.datamodule
        lon, lat = training_accelerations(dm.sets, dm.split)
        pl_module.net.set_rss(estimate_rss_params(lon, lat, base=pl_module.rss))

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if pl_module.rss is None:
            return
        pl_module.save_hyperparameters({"model": pl_module.net.config.to_dict()})
        note(f"RSS parameters of the network: {pl_module.rss.to_dict()}")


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
