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

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import lightning as L
import numpy as np
import torch
from jsonargparse.typing import NonNegativeFloat, NonNegativeInt, PositiveFloat, PositiveInt
from lightning.pytorch.callbacks import Callback
from lightning.pytorch.plugins.precision import MixedPrecision
from lightning.pytorch.utilities import grad_norm, rank_zero_warn
from torch import Tensor, nn

from safecast.core.errors import ConfigError, TrainingError
from safecast.core.forecast import Forecast
from safecast.core.io import check_checkpoint
from safecast.data.accelerations import training_accelerations
from safecast.data.datamodule import TrajectoryDataModule
from safecast.data.sampling import derived_seed, global_seed
from safecast.evaluation.metrics import ForecastMetrics, SampleADE
from safecast.evaluation.protocol import Evaluation, evaluation_forecast
from safecast.models.baselines import ConstantVelocity
from safecast.models.cslstm import CSLSTMConfig
from safecast.models.registry import Network, build_network
from safecast.models.safecast import SafeCastConfig
from safecast.safety.params import RSSParams, estimate_rss_params
from safecast.training import losses
from safecast.training.callbacks import RSSEstimation
from safecast.training.notes import note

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
    """SafeCast in Lightning.

    Args:
        model: SafeCast's configuration (variant, ablation switches, widths, RSS parameters;
            or its ``to_dict()``, as saved hyper-parameters hold it); its ``t_f``/``dt`` are the
            time base of every network.
        network: ``"safecast"`` (default) or the ``"cslstm"`` baseline
            (``safecast.models.registry``), trained and scored by the same losses and metrics.
        cslstm: CS-LSTM's sizes (published ones by default); used when ``network="cslstm"``.
        lr: Adam learning rate (paper: 1e-3).
        pretrain_epochs: epochs trained with the masked MSE of the ground-truth mode's means
            before switching to NLL + maneuver cross-entropy.
        maneuver_weight: weight of the maneuver cross-entropy beside the NLL.
        restart_epochs: CosineAnnealingWarmRestarts period T_0 in epochs.
        rate_hz: model rate of the future points (5 Hz highway, 2 Hz ApolloScape).
        estimate_rss: estimate the RSS accelerations from the training split at the start of
            fitting (docs/design.md, "RSS"); the values are printed and stored in the checkpoint.
        nonfinite_loss: what a non-finite training loss does: ``"raise"`` stops the run with a
            :class:`TrainingError` naming the batch's recordings, vehicles and frames;
            ``"skip"`` skips that batch's update, counts it (``train/skipped_batches``) and
            warns. (Skipping is for single-process runs: under DDP every rank must step.)
        init_checkpoint: fine-tuning: a checkpoint whose network weights and RSS parameters
            ``fit`` starts from (the RSS parameters are kept, not re-estimated); optimiser,
            schedule and epochs start afresh. A resumed run (``--ckpt_path``) overrides it.
        evaluation: how validation, test and ``predict`` forecast and score (horizons, per-type
            metrics, the point forecast, test-time mirroring, ensemble members:
            :class:`~safecast.evaluation.protocol.Evaluation`); ``test``/``predict`` may set it
            against a checkpoint trained with another.
        ensemble_size: networks whose weights the checkpoint holds beside the module's own
            (``members.<k>``; a checkpoint ``safecast ensemble`` wrote), averaged with it like
            ``model.evaluation.ensemble_members``, which add to them.

    Reproducibility: at the start of every training epoch the global torch RNG (GUF noise,
    dropout) is reseeded from (``seed_everything``'s seed, epoch, rank), and the training
    loader's order is a function of (``data.seed``, that seed, epoch) — so a run resumed from
    ``last.ckpt`` reaches the same weights as an uninterrupted one.
    """

    def __init__(
        self,
        model: SafeCastConfig | None = None,
        network: Network = "safecast",
        cslstm: CSLSTMConfig | None = None,
        lr: PositiveFloat = 1e-3,
        pretrain_epochs: NonNegativeInt = 1,
        maneuver_weight: NonNegativeFloat = 1.0,
        restart_epochs: PositiveInt = 5,
        rate_hz: PositiveFloat = 5.0,
        estimate_rss: bool = True,
        nonfinite_loss: Literal["raise", "skip"] = "raise",
        init_checkpoint: str | None = None,
        evaluation: Evaluation | None = None,
        ensemble_size: NonNegativeInt = 0,
    ) -> None:
        super().__init__()
        # plain numbers in hparams.yaml (the constrained types are float/int subclasses)
        lr, maneuver_weight, rate_hz = float(lr), float(maneuver_weight), float(rate_hz)
        pretrain_epochs, restart_epochs = int(pretrain_epochs), int(restart_epochs)
        ensemble_size = int(ensemble_size)
        self.save_hyperparameters()
        self.skipped_batches = 0
        config = SafeCastConfig.from_dict(model) if isinstance(model, dict) else model
        self.config = config or SafeCastConfig()
        # dt is derived from the rate; a value typed by hand (not the default) must agree.
        typed = self.config.dt != SafeCastConfig.dt
        if typed and abs(self.config.dt * rate_hz - 1.0) > 1e-6:
            raise ConfigError(
                f"model.model.dt = {self.config.dt:g} s contradicts model.rate_hz = {rate_hz:g} "
                "(dt is derived from the rate: drop model.model.dt)"
            )
        self.config = replace(self.config, dt=1.0 / rate_hz)
        self.net = build_network(network, self.config, cslstm)
        self.evaluation = Evaluation.of(evaluation)
        self.save_hyperparameters({"evaluation": self.evaluation.to_dict()})
        option = "model.evaluation.ensemble_members"
        distinct_checkpoints(self.evaluation.ensemble_members, option)
        self.members = nn.ModuleList(
            [build_network(network, self.config, cslstm) for _ in range(ensemble_size)]
            + [
                load_network(
                    path, option, build_network(network, self.config, cslstm), self.hparams
                )
                for path in self.evaluation.ensemble_members
            ]
        )
        self.initialised = False
        self.scoring_rss: RSSParams | None = None
        t_f = self.config.t_f
        self.references = nn.ModuleDict(
            {
                prefix: ConstantVelocity(dt=1.0 / rate_hz, t_f=t_f, velocity=velocity)
                for prefix, (_, velocity) in REFERENCES.items()
            }
        )
        self.sample_ade = SampleADE()
        self.test_pass: TestPass | None = None
        scored = {"val": True, "test": True, **dict.fromkeys(REFERENCES, False)}
        self.scores = nn.ModuleDict(
            {
                prefix: ForecastMetrics(
                    rate_hz,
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

    @property
    def rss(self) -> RSSParams | None:
        """The RSS parameters the network uses (its ``rss`` buffer; None for a network without
        RSS: CS-LSTM)."""
        return getattr(self.net.config, "rss", None)

    def configure_callbacks(self) -> list[Callback]:
        """``RSSEstimation`` when the RSS accelerations are estimated from the training split.
        (Weight averaging is Lightning's own: add ``EMAWeightAveraging`` or
        ``StochasticWeightAveraging`` to ``trainer.callbacks``.)"""
        if self.hparams.estimate_rss and self.rss is not None:
            return [RSSEstimation()]
        return []

    def setup(self, stage: str) -> None:
        if stage in ("fit", "validate", "test"):
            self.scoring_rss = self.data_rss()
        if stage == "fit" and len(self.members):
            raise ConfigError(
                "model.evaluation.ensemble_members is an evaluation option (test, predict): "
                "train each member by a run of its own, then test one with the others as members"
            )
        if stage == "fit" and self.hparams.init_checkpoint and not self.initialised:
            self.load_initial_weights(self.hparams.init_checkpoint)

    def data_rss(self) -> RSSParams:
        """The RSS limits every forecast is scored by — the safety metrics' safe distances:
        estimated from the training split of the trainer's data (``estimate_rss_params`` over
        ``model.model.rss``), whatever the network or its own RSS parameters, so that every model
        tested on the same data is scored alike; ``model.model.rss`` as configured when there is
        no training split to estimate from."""
        datamodule = getattr(self.trainer, "datamodule", None) if self._trainer else None
        base = self.config.rss
        if not isinstance(datamodule, TrajectoryDataModule):
            return base
        lon, lat = training_accelerations(datamodule.sets, datamodule.split)
        if not lon.size or not lat.size:
            note("no training accelerations: safety scored with model.model.rss")
            return base
        return estimate_rss_params(lon, lat, base=base)

    def load_initial_weights(self, path: str) -> None:
        """Start ``fit`` from the weights and RSS parameters of the checkpoint ``path`` (fine-
        tuning, e.g. a SUMO model on real recordings); optimiser and epochs start afresh."""
        load_network(path, "model.init_checkpoint", self.net)
        self.initialised = True
        note(f"initial weights from {path}")

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """Move a legacy checkpoint's RSS parameters into its state dict (``move_legacy_rss``);
        the members the checkpoint does not hold (``model.evaluation.ensemble_members``, after
        its own ``ensemble_size``) keep the weights loaded from their files."""
        move_legacy_rss(checkpoint, self.net)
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
        if self.scoring_rss is None:
            self.scoring_rss = self.data_rss()
        params = self.scoring_rss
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
        # one fused kernel for every tensor: 1.1 ms against 7.1 ms per step on 2 CPU threads;
        # Lightning refuses gradient clipping of a fused optimizer under mixed precision
        mixed = self._trainer is not None and isinstance(
            self._trainer.precision_plugin, MixedPrecision
        )
        fused = self.device.type in ("cpu", "cuda") and not mixed
        optimizer = torch.optim.Adam(self.parameters(), lr=self.hparams.lr, fused=fused)
        scheduler = torch.optim.lr_scheduler.CosineAnnealingWarmRestarts(
            optimizer, T_0=max(1, self.hparams.restart_epochs)
        )
        return {
            "optimizer": optimizer,
            "lr_scheduler": {"scheduler": scheduler, "interval": "epoch"},
        }


def move_legacy_rss(checkpoint: dict[str, Any], net: nn.Module) -> None:
    """Checkpoints written before the RSS parameters became the ``net.rss`` buffer kept them
    beside the state dict (``rss_params``): move them into it (for a ``net`` with RSS)."""
    state = checkpoint["state_dict"]
    if "rss_params" in checkpoint and "net.rss" not in state and hasattr(net, "rss"):
        values = RSSParams.from_dict(checkpoint["rss_params"]).to_tuple()
        state["net.rss"] = torch.tensor(values, dtype=torch.float64)


SAME_NETWORK = ("network", "rate_hz", "model", "cslstm")
"""Hyper-parameters an ensemble member shares with the module it joins (``model`` but for its
RSS parameters, which each run estimates from its own training split)."""


def check_same_network(
    path: str, option: str, theirs: Mapping[str, Any], ours: Mapping[str, Any]
) -> None:
    """``ConfigError`` naming the first hyper-parameter (of :data:`SAME_NETWORK`: the network,
    its time base and configuration) on which the checkpoint ``path`` (``theirs``) differs from
    the module it joins (``ours``); one that either side does not record is not compared."""
    for key in SAME_NETWORK:
        mine, other = ours.get(key), theirs.get(key)
        if key == "model" and mine is not None and other is not None:
            mine, other = _network_config(mine), _network_config(other)
            names = sorted(k for k in mine if mine[k] != other.get(k))
            if names:
                key, mine, other = f"model.{names[0]}", mine[names[0]], other.get(names[0])
        if mine is not None and other is not None and mine != other:
            raise ConfigError(
                f"{option}: {path} holds a different network ({key} = {other!r} there, "
                f"{mine!r} here): an ensemble averages runs of one network on one time base"
            )


def _network_config(value: Any) -> dict[str, Any]:
    """A saved ``model`` hyper-parameter as its full ``SafeCastConfig`` dict, without what each
    run sets itself (the RSS parameters; ``dt``, which follows ``rate_hz``)."""
    config = value if isinstance(value, SafeCastConfig) else SafeCastConfig.from_dict(dict(value))
    return {k: v for k, v in config.to_dict().items() if k not in ("rss", "dt")}


def network_digests(path: str, option: str) -> list[str]:
    """A digest of the weights of each network the checkpoint ``path`` holds (its own, then
    each embedded ensemble member's ``members.<k>``)."""
    state = check_checkpoint(path, option)["state_dict"]
    groups: dict[str, list[str]] = {}
    for key in sorted(state):
        parts = key.split(".")
        if parts[0] in ("net", "members"):
            groups.setdefault(".".join(parts[: 1 if parts[0] == "net" else 2]), []).append(key)
    digests = []
    for group, keys in groups.items():
        sha = hashlib.sha256()
        for key in keys:
            sha.update(key.removeprefix(group).encode())
            sha.update(state[key].detach().cpu().contiguous().numpy().tobytes())
        digests.append(sha.hexdigest())
    return digests


def distinct_checkpoints(paths: Sequence[str], option: str) -> None:
    """``ConfigError`` when two networks among the checkpoints ``paths`` (and the ensemble
    members they hold) have the same weights: one run twice in an ensemble."""
    seen: dict[str, str] = {}
    for path in paths:
        if not Path(path).is_file():
            continue
        for digest in network_digests(path, option):
            if digest in seen:
                twice = path if seen[digest] == path else f"{path} and {seen[digest]}"
                raise ConfigError(
                    f"{option}: {twice} hold the same network (the same weights): an ensemble "
                    "averages different runs"
                )
            seen[digest] = path


def load_network(
    path: str, option: str, net: nn.Module, like: Mapping[str, Any] | None = None
) -> nn.Module:
    """Load into ``net`` the network weights (RSS parameters included) of the Lightning
    checkpoint ``path`` — the one place a network is read from another run's checkpoint
    (fine-tuning, ensemble members): a strict state dict, so a missing file or a different
    network is a ``ConfigError`` naming ``option`` and the file; with ``like`` (the joining
    module's hyper-parameters), the checkpoint's must agree (:func:`check_same_network`)."""
    checkpoint = check_checkpoint(path, option)
    if like is not None:
        check_same_network(path, option, checkpoint.get("hyper_parameters") or {}, like)
    move_legacy_rss(checkpoint, net)
    state = {k[4:]: v for k, v in checkpoint["state_dict"].items() if k.startswith("net.")}
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as error:
        wrong = "; ".join(line.strip() for line in str(error).splitlines()[1:3])
        raise ConfigError(
            f"{option}: {path} holds a different network than model.* configures ({wrong}); "
            "give the same model.model/model.network settings as the run that wrote it"
        ) from None
    return net
