"""LightningModule: SafeCast training (MSE pre-training, then NLL + maneuver CE) and evaluation.

Ground-truth maneuvers select the mode the loss trains: in training they are passed to the
network's ``forward(batch, maneuvers)``, which then decodes that mode only (the one the loss
reads; no other output depends on them). Validation and test never pass them and score the
point forecast (``model.evaluation.point_forecast``: the most probable mode by default, or the
mixture mean) and never look at the labels except to compute maneuver accuracy. Every test also
evaluates two constant-velocity references (last two points, ``cv/``; mean observed velocity,
``cvm/``) on the same batches with the same metrics.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import lightning as L
import numpy as np
import torch
from jsonargparse.typing import NonNegativeFloat, NonNegativeInt
from lightning.pytorch.cli import LRSchedulerCallable, OptimizerCallable
from lightning.pytorch.plugins.precision import MixedPrecision
from lightning.pytorch.utilities import grad_norm, rank_zero_warn
from torch import Tensor, nn

from safecast.core.errors import ConfigError, TrainingError
from safecast.core.forecast import Forecast
from safecast.data.sampling import derived_seed, global_seed
from safecast.evaluation.metrics import ForecastMetrics, SampleADE
from safecast.evaluation.protocol import Evaluation, evaluation_forecast
from safecast.models.baselines import ConstantVelocity
from safecast.safety.limits import RSSLimits
from safecast.safety.params import RSSParams
from safecast.training import losses
from safecast.training.checkpoints import distinct_checkpoints, load_network, network_spec
from safecast.training.migration import migrate
from safecast.training.notes import note
from safecast.training.rss_limits import training_split_limits

HIGHWAY = RSSParams.highway()
"""The default RSS parameters (``model.rss``): the paper's highway ρ and μ."""
REFERENCES = {"cv": ("constant_velocity", "last"), "cvm": ("mean_velocity", "mean")}
"""Kinematic references scored on every test batch: log prefix → (results name, velocity):
constant velocity from the last two points (``cv/``) and from the mean observed velocity
(``cvm/``)."""


@dataclass(frozen=True)
class TestPass:
    """What the last ``test`` saw beyond its logged metrics, for the report's figures: the RMSE
    per future step (metres, ``[T_f]``) of the model and of constant velocity — the same metric
    state as the logged ``rmse_<h>s`` — and every tested sample's ADE in loader order."""

    rmse_per_step: np.ndarray
    cv_rmse_per_step: np.ndarray
    sample_ade: np.ndarray


def test_results(logged: dict[str, float]) -> dict[str, dict[str, float]]:
    """What ``trainer.test()`` returns (``test/…``, ``cv/…``, ``cvm/…``) as results per row:
    ``{"model": …, "constant_velocity": …, "mean_velocity": …}``."""
    rows = {"test": "model", **{prefix: name for prefix, (name, _) in REFERENCES.items()}}
    results: dict[str, dict[str, float]] = {}
    for key, value in logged.items():
        prefix, _, name = key.partition("/")
        if prefix in rows:
            results.setdefault(rows[prefix], {})[name] = float(value)
    return results


class SafeCastModule(L.LightningModule):
    """SafeCast in Lightning: a network trained and scored by the framework's losses and metrics.

    Args:
        net: the network (``model.net``: SafeCast, SafeCast-small or the CS-LSTM baseline, or
            any ``nn.Module`` whose ``forward(batch)`` returns a ``Forecast`` and whose
            ``config`` dataclass holds its time base ``t_f``/``dt``, which the command line links
            from the data); its ``config`` rebuilds it from a checkpoint.
        optimizer: builds the optimizer from the parameters (``model.optimizer``;
            ``experiments/base.yaml``: Adam at 1e-3, the paper's). One whose ``fused`` is left
            unset is fused where it can be (on the CPU or a GPU, without mixed precision).
        scheduler: builds the learning-rate schedule from the optimizer, stepped every epoch
            (``model.scheduler``; ``experiments/base.yaml``: cosine warm restarts every 5
            epochs); None keeps the rate constant.
        pretrain_epochs: epochs trained with the masked MSE of the ground-truth mode's means
            before switching to NLL + maneuver cross-entropy.
        maneuver_weight: weight of the maneuver cross-entropy beside the NLL.
        rss: the RSS parameters of the environment (ρ, μ; ``estimate_rss_params`` replaces the
            accelerations): the run's limits (``self.rss``) start from them.
        estimate_rss: estimate the run's RSS limits from the training split at the start of
            ``fit`` (``training.rss_limits``; docs/design.md, "RSS"); off, they stay ``rss``.
        nonfinite_loss: what a non-finite training loss does: ``"raise"`` stops the run with a
            :class:`TrainingError` naming the batch's recordings, vehicles and frames;
            ``"skip"`` skips that batch's update, counts it (``train/skipped_batches``) and
            warns. (Skipping is for single-process runs: under DDP every rank must step.)
        init_checkpoint: fine-tuning: a checkpoint whose network weights and RSS limits ``fit``
            starts from (the limits are kept, not re-estimated); optimiser, schedule and epochs
            start afresh. A resumed run (``--ckpt_path``) overrides it.
        evaluation: how validation, test and ``predict`` forecast and score (horizons, per-type
            metrics, the point forecast, test-time mirroring, ensemble members:
            :class:`~safecast.evaluation.protocol.Evaluation`); ``test``/``predict`` may set it
            against a checkpoint trained with another.
        ensemble_size: networks whose weights the checkpoint holds beside the module's own
            (``members.<k>``, copies of ``net``; a checkpoint ``safecast ensemble`` wrote),
            averaged with it like ``model.evaluation.ensemble_members``, which add to them.

    The run's RSS limits are one object, ``self.rss`` (:class:`RSSLimits`): a network that reads
    RSS limits holds its own as ``rss`` until the module puts the run's there, and the safety
    metrics score with the same; checkpoints carry them. Each ensemble member keeps its own.

    Reproducibility: at the start of every training epoch the global torch RNG (GUF noise,
    dropout) is reseeded from (``seed_everything``'s seed, epoch, rank), and the training
    loader's order is a function of (``data.seed``, that seed, epoch) — so a run resumed from
    ``last.ckpt`` reaches the same weights as an uninterrupted one.
    """

    def __init__(
        self,
        net: nn.Module,
        optimizer: OptimizerCallable = torch.optim.Adam,
        scheduler: LRSchedulerCallable | None = None,
        pretrain_epochs: NonNegativeInt = 1,
        maneuver_weight: NonNegativeFloat = 1.0,
        rss: RSSParams = HIGHWAY,
        estimate_rss: bool = True,
        nonfinite_loss: Literal["raise", "skip"] = "raise",
        init_checkpoint: str | None = None,
        evaluation: Evaluation | None = None,
        ensemble_size: NonNegativeInt = 0,
    ) -> None:
        super().__init__()
        # plain numbers in hparams.yaml (the constrained types are float/int subclasses)
        maneuver_weight, pretrain_epochs = float(maneuver_weight), int(pretrain_epochs)
        ensemble_size = int(ensemble_size)
        self.save_hyperparameters(ignore=["net"])
        self.net = net
        self.optimizer, self.scheduler = optimizer, scheduler
        self.rss = RSSLimits(rss)
        if isinstance(getattr(net, "rss", None), RSSLimits):
            net.rss = self.rss
        self.evaluation = Evaluation.of(evaluation)
        self.save_hyperparameters(
            {
                "net": network_spec(net),
                "optimizer": component_spec(self.hparams.optimizer),
                "scheduler": component_spec(self.hparams.scheduler),
                "rss": rss.to_dict(),
                "evaluation": self.evaluation.to_dict(),
            }
        )
        self.skipped_batches = 0
        option = "model.evaluation.ensemble_members"
        distinct_checkpoints(self.evaluation.ensemble_members, option)
        self.members = nn.ModuleList([copy.deepcopy(net) for _ in range(ensemble_size)])
        for path in self.evaluation.ensemble_members:
            member = copy.deepcopy(net)
            load_network(path, option, member, self.hparams)
            self.members.append(member)
        self.initialised = False
        t_f, dt = net.config.t_f, net.config.dt
        self.references = nn.ModuleDict(
            {
                prefix: ConstantVelocity(dt=dt, t_f=t_f, velocity=velocity)
                for prefix, (_, velocity) in REFERENCES.items()
            }
        )
        self.sample_ade = SampleADE()
        self.test_pass: TestPass | None = None
        scored = {"val": True, "test": True, **dict.fromkeys(REFERENCES, False)}
        self.scores = nn.ModuleDict(
            {
                prefix: ForecastMetrics(
                    1.0 / dt,
                    self.evaluation.horizons_s,
                    t_f,
                    self.evaluation.per_type_metrics,
                    distribution=own,
                    mixture=prefix == "test",
                    point=self.evaluation.point_forecast,
                    prefix=f"{prefix}/",
                )
                for prefix, own in scored.items()
            }
        )

    def setup(self, stage: str) -> None:
        """``fit`` sets the run's RSS limits, once: a fine-tuning's from its
        ``model.init_checkpoint`` (with its weights), else estimated from the training split
        (``model.estimate_rss``), else ``model.rss``; a resumed run's checkpoint then restores
        its own."""
        if stage != "fit":
            return
        if len(self.members):
            raise ConfigError(
                "model.evaluation.ensemble_members is an evaluation option (test, predict): "
                "train each member by a run of its own, then test one with the others as members"
            )
        if self.hparams.init_checkpoint:
            if not self.initialised:
                self.load_initial_weights(self.hparams.init_checkpoint)
        elif self.hparams.estimate_rss:
            datamodule = self.trainer.datamodule if self._trainer else None
            base = RSSParams.from_dict(self.hparams.rss)
            self.rss.set(training_split_limits(datamodule, base))
        note(f"RSS limits of the run: {self.rss.params.to_dict()}")

    def load_initial_weights(self, path: str) -> None:
        """Start ``fit`` from the weights and RSS limits of the checkpoint ``path`` (fine-tuning,
        e.g. a SUMO model on real recordings); optimiser and epochs start afresh."""
        checkpoint = load_network(path, "model.init_checkpoint", self.net)
        self.rss.load_state_dict({"values": checkpoint["state_dict"]["rss.values"]})
        self.initialised = True
        note(f"initial weights from {path}")

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """An 0.3/0.4 checkpoint in today's layout (``training.migration``); the members the
        checkpoint does not hold (``model.evaluation.ensemble_members``, after its own
        ``ensemble_size``) keep the weights loaded from their files."""
        migrate(checkpoint)
        state = checkpoint["state_dict"]
        for key, value in self.members.state_dict().items():
            state.setdefault(f"members.{key}", value)

    def forward(self, batch: dict[str, Tensor]) -> Forecast:
        """The evaluation forecast (``evaluation_forecast``): the network's, or the average of
        the forecasts of the network and the ensemble members, each with test-time mirroring
        also of the mirror image (mapped back)."""
        nets = [self.net, *self.members]
        return evaluation_forecast(nets, batch, self.evaluation.test_time_mirror)

    def on_train_epoch_start(self) -> None:
        torch.manual_seed(derived_seed(global_seed(), self.current_epoch, self.global_rank))

    def training_step(self, batch: dict[str, Tensor], batch_idx: int) -> Tensor | None:
        pretraining = self.current_epoch < self.hparams.pretrain_epochs
        out = self.net(batch, (batch["lat_maneuver"], batch["lon_maneuver"]))
        parts = losses.forecast_loss(
            out,
            batch,
            nll=not pretraining,
            ce_weight=self.hparams.maneuver_weight,
        )
        size = batch["fut"].shape[0]
        if not torch.isfinite(parts["loss"]):
            message = self._nonfinite_message(out, batch, batch_idx)
            if self.hparams.nonfinite_loss == "raise":
                raise TrainingError(message)
            self.skipped_batches += 1
            rank_zero_warn(f"{message}; batch skipped ({self.skipped_batches} so far)")
            self.log("train/skipped_batches", float(self.skipped_batches), reduce_fx="max")
            return None
        phase = "mse" if pretraining else "nll"
        self.log(f"train/{phase}", parts["traj"], batch_size=size)
        self.log("train/maneuver_ce", parts["ce"], batch_size=size)
        self.log("train/loss", parts["loss"], prog_bar=True, batch_size=size)
        return parts["loss"]

    def _nonfinite_message(self, out: Forecast, batch: dict[str, Tensor], index: int) -> str:
        """Which samples of the batch gave the non-finite loss (recording, vehicle, frame)."""
        bad = ~torch.isfinite(out.traj).flatten(1).all(1)
        bad |= ~torch.isfinite(batch["hist"]).flatten(1).all(1)
        bad |= ~torch.isfinite(batch["fut"]).flatten(1).all(1)
        rows = bad.nonzero().flatten() if bad.any() else torch.arange(len(bad))
        names = getattr(getattr(self.trainer, "datamodule", None), "sets", None) or []
        listed = []
        for row in rows[:5].tolist():
            rec, vehicle, frame = batch["meta"][row].tolist()
            name = names[rec].dense.name if rec < len(names) else f"recording {rec}"
            listed.append(f"{name} vehicle {vehicle} frame {frame}")
        more = f" and {len(rows) - 5} more" if len(rows) > 5 else ""
        return (
            f"non-finite training loss at epoch {self.current_epoch}, batch {index}; "
            f"samples: {'; '.join(listed)}{more}"
        )

    def on_before_optimizer_step(self, optimizer: torch.optim.Optimizer) -> None:
        """Log the total gradient 2-norm (before clipping) at the logging cadence."""
        if self.trainer.global_step % max(1, self.trainer.log_every_n_steps) == 0:
            total = grad_norm(self, norm_type=2).get("grad_2.0_norm_total")
            if total is not None:
                self.log("train/grad_norm", total)

    def _evaluate(self, batch: dict[str, Tensor], stage: str) -> None:
        params = self.rss.params
        out = self(batch)
        self.scores[stage].update(out, batch, params)
        if stage == "test":
            point = out.point(self.evaluation.point_forecast)
            self.sample_ade.update(point, batch["fut"], batch["fut_mask"])
            for prefix, reference in self.references.items():
                self.scores[prefix].update(reference(batch), batch, params)

    def validation_step(self, batch: dict[str, Tensor], batch_idx: int) -> None:
        self._evaluate(batch, "val")

    def test_step(self, batch: dict[str, Tensor], batch_idx: int) -> None:
        self._evaluate(batch, "test")

    def on_validation_epoch_end(self) -> None:
        self._log_scores("val")

    def on_test_epoch_end(self) -> None:
        self.test_pass = TestPass(
            self.scores["test"]["rmse"].compute_per_step().cpu().numpy(),
            self.scores["cv"]["rmse"].compute_per_step().cpu().numpy(),
            self.sample_ade.compute().cpu().numpy(),
        )
        self.sample_ade.reset()
        self._log_scores("test", *REFERENCES)

    def _log_scores(self, *prefixes: str) -> None:
        for prefix in prefixes:
            self.log_dict(self.scores[prefix].compute())
            self.scores[prefix].reset()

    def predict_step(self, batch: dict[str, Tensor], batch_idx: int) -> dict[str, Tensor]:
        out = self(batch)
        return {
            "traj": out.traj,
            "mode_prob": out.mode_log_probs().exp(),
            "point": out.point(self.evaluation.point_forecast),
            "origin": batch["origin"],
            "heading": batch["heading"],
            "meta": batch["meta"],
            "agent_type": batch["agent_type"][:, 0],
            "fut": batch["fut"],
            "fut_mask": batch["fut_mask"],
        }

    def configure_optimizers(self) -> dict[str, Any]:
        """``model.optimizer`` over the parameters, fused where it can be when its ``fused`` is
        unset (one kernel for every tensor: 1.1 ms against 7.1 ms per step on 2 CPU threads;
        Lightning refuses gradient clipping of a fused optimizer under mixed precision), and
        ``model.scheduler`` over it, stepped every epoch."""
        optimizer = built("model.optimizer", self.optimizer, self.parameters())
        mixed = self._trainer is not None and isinstance(
            self._trainer.precision_plugin, MixedPrecision
        )
        fusable = self.device.type in ("cpu", "cuda") and not mixed
        if fusable and "fused" in optimizer.defaults and optimizer.defaults["fused"] is None:
            optimizer = self.optimizer(self.parameters(), fused=True)
        configured: dict[str, Any] = {"optimizer": optimizer}
        if self.scheduler is not None:
            schedule = built("model.scheduler", self.scheduler, optimizer)
            configured["lr_scheduler"] = {"scheduler": schedule, "interval": "epoch"}
        return configured


def built(option: str, build: Callable[..., Any], *args: Any) -> Any:
    """``build(*args)``; the ``ValueError`` or ``TypeError`` of a setting it refuses (a negative
    learning rate, a period of 0) is a ``ConfigError`` naming ``option``."""
    try:
        return build(*args)
    except (ValueError, TypeError) as error:
        raise ConfigError(f"{option}: {error}") from None


def component_spec(value: Any) -> Any:
    """A component as saved hyper-parameters hold it: a class by its ``class_path`` (what the
    command line gives is already a spec)."""
    if isinstance(value, type):
        return {"class_path": f"{value.__module__}.{value.__qualname__}"}
    return value
