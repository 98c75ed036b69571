"""Lightning callbacks the framework adds itself (``SafeCastModule.configure_callbacks``)."""

from __future__ import annotations

from typing import Any

import lightning as L
from lightning.pytorch.callbacks import Callback, EMAWeightAveraging
from lightning.pytorch.trainer.states import TrainerFn
from lightning.pytorch.utilities import rank_zero_info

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


class WeightEMA(EMAWeightAveraging):
    """An exponential moving average of the weights (and buffers) is what validation scores,
    checkpoints hold and testing uses (Lightning's ``EMAWeightAveraging``).

    The average starts at the first step after the ``start_epoch`` MSE pre-training epochs, so it
    mixes only weights trained on the final objective; until then validation and checkpoints see
    the weights as they are. Resuming restores both the raw weights and the average; loading a
    checkpoint outside fitting (``test``, ``predict``) keeps its ``state_dict``, the average,
    whichever instance of this callback the trainer holds.
    """

    def __init__(self, decay: float, start_epoch: int) -> None:
        super().__init__(decay=decay)
        self.start_epoch = start_epoch

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        batches = trainer.num_training_batches // max(1, trainer.accumulate_grad_batches)
        self.update_starting_at_step = self.start_epoch * batches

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
