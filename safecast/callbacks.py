"""Lightning callbacks the framework adds itself (``SafeCastModule.configure_callbacks``; the
CLI adds :class:`InterruptReport` to every ``fit``)."""

from __future__ import annotations

from typing import Any

import lightning as L
from lightning.pytorch.callbacks import (
    Callback,
    EMAWeightAveraging,
    ModelCheckpoint,
    WeightAveraging,
)
from lightning.pytorch.trainer.states import TrainerFn
from lightning.pytorch.utilities import rank_zero_info, rank_zero_warn
from lightning.pytorch.utilities.exceptions import SIGTERMException

from safecast.errors import ConfigError
from safecast.safety.params import estimate_rss_params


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
        lon, lat = trainer.datamodule.train_accelerations()
        pl_module.net.set_rss(estimate_rss_params(lon, lat, base=pl_module.rss))

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if pl_module.rss is None:
            return
        pl_module.save_hyperparameters({"model": pl_module.net.config.to_dict()})
        rank_zero_info(f"RSS parameters of the network: {pl_module.rss.to_dict()}")


class InterruptReport(Callback):
    """Says what a SIGTERM (a scheduler's pre-emption, ``kill``) cost a ``fit``: Lightning stops
    after the current batch without saving it, so the epoch in progress is lost and the last
    finished epoch's ``last.ckpt`` is where ``--ckpt_path last`` resumes."""

    def on_exception(
        self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException
    ) -> None:
        if not isinstance(exception, SIGTERMException) or trainer.state.fn != TrainerFn.FITTING:
            return
        saved = [
            cb.last_model_path or cb.best_model_path
            for cb in trainer.checkpoint_callbacks
            if isinstance(cb, ModelCheckpoint) and (cb.last_model_path or cb.best_model_path)
        ]
        where = (
            f"{saved[0]} holds the last finished epoch; resume with --ckpt_path last"
            if saved
            else "no checkpoint was written yet: the run starts over"
        )
        rank_zero_warn(
            f"SIGTERM at epoch {trainer.current_epoch}, step {trainer.global_step}: that epoch's "
            f"progress is lost; {where}"
        )


class _StartedAveraging(WeightAveraging):
    """Lightning's weight averaging whose hooks act only once the average holds a model: until
    then validation, checkpoints and the end of training see the weights as they are. Resuming
    restores both the raw weights and the average; loading a checkpoint outside fitting
    (``test``, ``predict``) keeps its ``state_dict``, the average, whichever instance of the
    callback the trainer holds."""

    def _averaging(self) -> bool:
        return self._average_model is not None and int(self._average_model.n_averaged) > 0

    def on_validation_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._averaging():
            super().on_validation_epoch_start(trainer, pl_module)

    def on_validation_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._averaging():
            super().on_validation_epoch_end(trainer, pl_module)

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._averaging():
            super().on_train_end(trainer, pl_module)

    def on_save_checkpoint(
        self, trainer: L.Trainer, pl_module: L.LightningModule, checkpoint: dict[str, Any]
    ) -> None:
        if self._averaging():
            super().on_save_checkpoint(trainer, pl_module, checkpoint)

    def on_load_checkpoint(
        self, trainer: L.Trainer, pl_module: L.LightningModule, checkpoint: dict[str, Any]
    ) -> None:
        if trainer.state.fn == TrainerFn.FITTING and "current_model_state" in checkpoint:
            super().on_load_checkpoint(trainer, pl_module, checkpoint)


class WeightEMA(_StartedAveraging, EMAWeightAveraging):
    """An exponential moving average of the weights (and buffers) is what validation scores,
    checkpoints hold and testing uses (Lightning's ``EMAWeightAveraging``). The average starts
    at the first step after the ``start_epoch`` MSE pre-training epochs, so it mixes only
    weights trained on the final objective."""

    def __init__(self, decay: float, start_epoch: int) -> None:
        super().__init__(decay=decay)
        self.start_epoch = start_epoch

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        batches = trainer.num_training_batches // max(1, trainer.accumulate_grad_batches)
        self.update_starting_at_step = self.start_epoch * batches


class CycleWeightAverage(_StartedAveraging):
    """Stochastic weight averaging over the learning-rate cycles (SWA with a cyclical schedule):
    the equal-weight mean of the weights (and buffers) at the end of each of the last ``cycles``
    cosine cycles of ``cycle_epochs`` epochs, each taken after the cycle's last optimiser step.
    From the first of those cycle ends on it is what validation scores, checkpoints hold and
    testing uses. Cycles end where ``CosineAnnealingWarmRestarts`` restarts (epoch ``e`` with
    ``(e + 1) % cycle_epochs == 0``); the averaged ends must come after the ``start_epoch``
    MSE pre-training epochs."""

    def __init__(self, cycle_epochs: int, cycles: int, start_epoch: int) -> None:
        super().__init__()
        self.cycle_epochs, self.cycles, self.start_epoch = cycle_epochs, cycles, start_epoch
        self.first_end = 0

    def should_update(self, step_idx: int | None = None, epoch_idx: int | None = None) -> bool:
        """Never on Lightning's step/epoch schedule: ``on_train_batch_end`` updates at cycle
        ends (before that epoch's validation, which Lightning's epoch-end update would miss)."""
        return False

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        epochs = trainer.max_epochs if trainer.max_epochs is not None else -1
        last_end = (epochs // self.cycle_epochs) * self.cycle_epochs - 1
        self.first_end = last_end - (self.cycles - 1) * self.cycle_epochs
        if self.first_end < self.start_epoch:
            raise ConfigError(
                f"model.swa_cycles = {self.cycles}: trainer.max_epochs = {epochs} holds "
                f"{max(0, last_end + 1) // self.cycle_epochs} whole cycles of "
                f"model.restart_epochs = {self.cycle_epochs} epochs, the first averaged one "
                f"must end after the {self.start_epoch} pre-training epochs"
            )

    def on_train_batch_end(
        self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any,
        batch_idx: int,
    ) -> None:  # fmt: skip
        epoch = trainer.current_epoch
        if (
            trainer.is_last_batch
            and epoch >= self.first_end
            and (epoch + 1) % self.cycle_epochs == 0
        ):
            self._average_model.update_parameters(pl_module)
