"""Evaluation metrics (docs/design.md, "Evaluation protocol").

Every metric is a ``torchmetrics.Metric`` whose states are sums and counts reduced with
``dist_reduce_fx="sum"``, so results are exact across batches and under DDP. Sums are kept in
float64. Trajectory metrics take the point forecast, already made by the caller (the mixture
mean or the most probable mode's mean, ``Forecast.point``):

    pred      [B, T_f, 2]  predicted x, y (target frame, metres)
    fut       [B, T_f, 2]  ground truth
    fut_mask  [B, T_f]     True where the ground truth exists; other steps are ignored

Constructors pass ``**kwargs`` (``sync_on_compute``, ``compute_on_cpu``, ...) to ``Metric``.
Per-step metrics (``HorizonRMSE``, ``MeanNLL``) fix ``T_f`` at construction (``num_steps``,
by default the step of the longest horizon) so that every DDP rank holds states of the same
size even before its first update; ``update`` rejects any other ``T_f``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import Tensor
from torchmetrics import Metric, MetricCollection
from torchmetrics.classification import MulticlassAccuracy
from torchmetrics.utilities import dim_zero_cat
from torchmetrics.wrappers import MultitaskWrapper

from safecast.core.contract import AgentType, LatManeuver, LonManeuver
from safecast.core.errors import ConfigError
from safecast.core.forecast import Forecast, PointForecast, lon_labels_for
from safecast.core.gaussian import bivariate_nll
from safecast.safety.collisions import colliding_steps
from safecast.safety.params import RSSParams
from safecast.safety.violations import violated_steps

APOLLO_TYPE_GROUPS: dict[str, tuple[int, ...]] = {
    "vehicle": (AgentType.SMALL_VEHICLE, AgentType.BIG_VEHICLE),
    "pedestrian": (AgentType.PEDESTRIAN,),
    "bicycle": (AgentType.BICYCLE,),
}
"""ApolloScape challenge groups; ``PAD`` and ``OTHER`` are unscored."""

APOLLO_WEIGHTS: dict[str, float] = {"vehicle": 0.20, "pedestrian": 0.58, "bicycle": 0.22}
"""ApolloScape challenge weights for WSADE / WSFDE."""


def horizon_index(horizon_s: float, rate_hz: float) -> int:
    """Index in the future axis of the point ``horizon_s`` seconds ahead: round(k * rate) - 1.

    The horizon must fall on a sample (5 Hz: 1 s -> 4, 5 s -> 24; 2 Hz: 1 s -> 1, 3 s -> 5).
    """
    steps = horizon_s * rate_hz
    index = round(steps) - 1
    if index < 0 or abs(steps - round(steps)) > 1e-6:
        raise ValueError(f"horizon {horizon_s} s does not fall on a future sample at {rate_hz} Hz")
    return index


def check_horizons(horizons_s: Sequence[float], rate_hz: float, t_f: int) -> None:
    """The model's horizons must fall on its future samples: a horizon off the ``rate_hz`` grid
    or past ``t_f`` steps (the data's time base) is a ``ConfigError`` naming
    ``model.evaluation.horizons_s``."""
    if t_f < 1:
        raise ConfigError(f"t_f = {t_f} future steps: expected >= 1 (the data's window.fut_len)")
    for horizon in horizons_s:
        steps = horizon * rate_hz
        if abs(steps - round(steps)) > 1e-6:
            raise ConfigError(
                f"model.evaluation.horizons_s: {horizon:g} s falls on no future point at the "
                f"data's {rate_hz:g} Hz; give multiples of {1 / rate_hz:g} s"
            )
    longest = max(horizons_s)
    if round(longest * rate_hz) > t_f:
        raise ConfigError(
            f"model.evaluation.horizons_s: {longest:g} s needs {round(longest * rate_hz)} future "
            f"steps at the data's {rate_hz:g} Hz, but its windows hold {t_f}: give horizons up "
            f"to {t_f / rate_hz:g} s or a longer data window.fut_len"
        )


def _horizon_key(prefix: str, horizon_s: float) -> str:
    return f"{prefix}_{horizon_s:g}s"


def _check_traj(pred: Tensor, fut: Tensor, fut_mask: Tensor) -> None:
    if pred.ndim != 3 or pred.shape[-1] != 2:
        raise ValueError(f"pred must be [B, T_f, 2], got {tuple(pred.shape)}")
    if fut.shape != pred.shape:
        raise ValueError(f"fut must match pred {tuple(pred.shape)}, got {tuple(fut.shape)}")
    if fut_mask.shape != pred.shape[:2]:
        raise ValueError(
            f"fut_mask must be [B, T_f] = {tuple(pred.shape[:2])}, got {tuple(fut_mask.shape)}"
        )


def _displacements(pred: Tensor, fut: Tensor, fut_mask: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Per-sample ADE, FDE (at the last valid step) and whether the sample has a valid step."""
    mask = fut_mask.bool()
    dist = torch.linalg.vector_norm(pred.double() - fut.double(), dim=-1)
    n_valid = mask.sum(dim=1)
    ade = torch.where(mask, dist, 0.0).sum(dim=1) / n_valid.clamp(min=1)
    steps = torch.arange(mask.shape[1], device=mask.device)
    last = (steps * mask).argmax(dim=1, keepdim=True)
    fde = dist.gather(1, last).squeeze(1)
    return ade, fde, n_valid > 0


class _PerStepMean(Metric):
    """Sum and count of a per-step quantity over valid steps, read out at fixed horizons."""

    full_state_update = False
    higher_is_better = False

    def __init__(
        self,
        rate_hz: float,
        horizons_s: Sequence[float] = (1, 2, 3, 4, 5),
        num_steps: int | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        if not horizons_s:
            raise ValueError("horizons_s must not be empty")
        self.rate_hz = float(rate_hz)
        self.horizons_s = tuple(float(h) for h in horizons_s)
        self.horizon_indices = tuple(horizon_index(h, self.rate_hz) for h in self.horizons_s)
        needed = max(self.horizon_indices) + 1
        self.num_steps = needed if num_steps is None else int(num_steps)
        if self.num_steps < needed:
            raise ValueError(
                f"horizon {max(self.horizons_s)} s needs {needed} future steps at "
                f"{self.rate_hz} Hz, but num_steps={self.num_steps}"
            )
        zeros = torch.zeros(self.num_steps, dtype=torch.float64)
        self.add_state("value_sum", default=zeros.clone(), dist_reduce_fx="sum")
        self.add_state("count", default=zeros.clone(), dist_reduce_fx="sum")

    def _accumulate(self, values: Tensor, mask: Tensor) -> None:
        if values.shape[1] != self.num_steps:
            raise ValueError(
                f"expected T_f = {self.num_steps} future steps, got {values.shape[1]} "
                "(set num_steps to the future length)"
            )
        mask = mask.bool()
        self.value_sum += torch.where(mask, values.double(), 0.0).sum(dim=0)
        self.count += mask.sum(dim=0)

    def _per_step(self) -> Tensor:
        return self.value_sum / self.count

    def compute_per_step(self) -> Tensor:
        """The curve ``[num_steps]``, synchronised across processes like ``compute()``."""
        with self.sync_context(dist_sync_fn=self.dist_sync_fn, should_sync=self.sync_on_compute):
            return self._per_step().clone()

    def _at_horizons(self, per_step: Tensor, prefix: str) -> dict[str, Tensor]:
        return {
            _horizon_key(prefix, h): per_step[i]
            for h, i in zip(self.horizons_s, self.horizon_indices, strict=True)
        }


class HorizonRMSE(_PerStepMean):
    """RMSE at fixed horizons: sqrt(sum of squared Euclidean error / samples valid at that step).

    ``compute()`` returns ``{"rmse_1s", ..., "rmse_5s", "rmse_avg"}`` (keys follow
    ``horizons_s``; ``rmse_avg`` is the mean of the listed horizons' RMSEs, the "AVG" column).
    ``compute_per_step()`` returns the RMSE curve ``[num_steps]``. A step with no valid sample
    gives NaN.
    """

    def update(self, pred: Tensor, fut: Tensor, fut_mask: Tensor) -> None:
        """Accumulate squared errors of ``pred [B,T_f,2]`` against ``fut`` over ``fut_mask``."""
        _check_traj(pred, fut, fut_mask)
        self._accumulate((pred.double() - fut.double()).square().sum(dim=-1), fut_mask)

    def _per_step(self) -> Tensor:
        return super()._per_step().sqrt()

    def compute(self) -> dict[str, Tensor]:
        """RMSE per horizon and their average."""
        out = self._at_horizons(self._per_step(), "rmse")
        out["rmse_avg"] = torch.stack(list(out.values())).mean()
        return out


class MeanNLL(_PerStepMean):
    """Mean of per-sample, per-step NLL values (computed by the model side) over valid steps.

    ``compute()`` returns ``{"nll": mean over all valid (sample, step) pairs, "nll_1s", ...}``,
    the per-horizon entries averaging over samples valid at that step; ``compute_per_step()``
    returns the curve ``[num_steps]``. Values at masked steps are ignored, even if not finite.
    """

    def update(self, nll: Tensor, fut_mask: Tensor) -> None:
        """Accumulate ``nll [B,T_f]`` where ``fut_mask [B,T_f]`` is True."""
        if nll.ndim != 2:
            raise ValueError(f"nll must be [B, T_f], got {tuple(nll.shape)}")
        if fut_mask.shape != nll.shape:
            raise ValueError(
                f"fut_mask must match nll {tuple(nll.shape)}, got {tuple(fut_mask.shape)}"
            )
        self._accumulate(nll, fut_mask)

    def compute(self) -> dict[str, Tensor]:
        """Overall mean NLL and the mean at each horizon."""
        return {
            "nll": self.value_sum.sum() / self.count.sum(),
            **self._at_horizons(self._per_step(), "nll"),
        }


ELLIPSE_NOMINAL = {1: 1 - math.exp(-0.5), 2: 1 - math.exp(-2.0)}
"""Probability mass of a 2-D Gaussian inside its k-sigma ellipse: 39.3 % (k = 1), 86.5 % (2)."""


class EllipseCoverage(_PerStepMean):
    """Calibration: the fraction of true future points inside the predicted mode's ``k``-sigma
    ellipse, ``(z_x² + z_y² − 2ρ z_x z_y) / (1 − ρ²) <= k²`` with ``z = (y − μ) / σ``.

    A calibrated forecaster gives :data:`ELLIPSE_NOMINAL` (39.3 % at 1σ, 86.5 % at 2σ); less
    means over-confident, more under-confident. ``compute()`` returns ``{"cover<k>sigma",
    "cover<k>sigma_1s", ...}``.
    """

    higher_is_better = None

    def __init__(self, rate_hz: float, sigmas: int = 1, **kwargs: Any) -> None:
        super().__init__(rate_hz, **kwargs)
        if sigmas not in ELLIPSE_NOMINAL:
            raise ValueError(f"sigmas must be one of {sorted(ELLIPSE_NOMINAL)}, got {sigmas}")
        self.sigmas = sigmas

    def update(self, mode: Tensor, fut: Tensor, fut_mask: Tensor) -> None:
        """Accumulate ``mode [B,T_f,5]`` (μx, μy, σx, σy, ρ) against ``fut [B,T_f,2]``."""
        if mode.ndim != 3 or mode.shape[-1] != 5:
            raise ValueError(f"mode must be [B, T_f, 5], got {tuple(mode.shape)}")
        z = (fut.to(mode.dtype) - mode[..., :2]) / mode[..., 2:4]
        rho = mode[..., 4]
        squared = (z.square().sum(-1) - 2 * rho * z[..., 0] * z[..., 1]) / (1 - rho.square())
        self._accumulate((squared <= self.sigmas**2).to(torch.float64), fut_mask)

    def compute(self) -> dict[str, Tensor]:
        name = f"cover{self.sigmas}sigma"
        return {
            name: self.value_sum.sum() / self.count.sum(),
            **self._at_horizons(self._per_step(), name),
        }


def mixture_log_density(traj: Tensor, log_w: Tensor, points: Tensor) -> Tensor:
    """``log p(points)`` under the per-step mixture ``Σ_m w_m N(μ_mt, Σ_mt)`` (the density of
    ``gaussian.bivariate_nll``, with every per-mode term computed once, not per point):
    ``traj [B, M, T_f, 5]``, ``log_w [B, M]``, ``points [B, S, T_f, 2]`` → ``[B, S, T_f]``."""
    mu, sigma, rho = traj[..., :2], traj[..., 2:4], traj[..., 4]
    one_m_rho2 = 1.0 - rho.square()
    const = log_w[..., None] - bivariate_nll(traj, mu)  # the log density at the mode's mean
    z = (points[:, :, None] - mu[:, None]) / sigma[:, None]
    quad = (z.square().sum(-1) - 2.0 * rho[:, None] * z[..., 0] * z[..., 1]) / (
        2.0 * one_m_rho2[:, None]
    )
    return torch.logsumexp(const[:, None] - quad, dim=2)


class MixtureCoverage(_PerStepMean):
    """Calibration of the whole mixture: the fraction of true future points inside its highest-
    density regions of mass 39.3 % and 86.5 % (:data:`ELLIPSE_NOMINAL`, the masses of a
    Gaussian's 1σ/2σ ellipses), per step.

    The regions have no closed form for a mixture, so they are found by Monte Carlo: ``draws``
    points per sample and step from the mixture; the true point is inside a region if its
    density is at least the ``(1 − mass)`` quantile of theirs. To keep a test pass cheap only
    the first ``per_batch`` samples of every batch are scored (test batches are not shuffled,
    so this is a fixed, evenly spread subset). Draws come from the metric's own generator
    (seeded by ``seed``, again at every ``reset``), so a test run is reproducible, also the
    second one in a process; under DDP every rank draws its own
    points for its own batches, so the result agrees with a single process's only within the
    Monte Carlo noise (all other metrics here are exact). ``compute()`` returns
    ``{"mixture_cover1sigma", "mixture_cover1sigma_1s", ..., "mixture_cover2sigma", ...}``.
    """

    higher_is_better = None

    def __init__(
        self, rate_hz: float, draws: int = 64, per_batch: int = 32, seed: int = 0, **kwargs: Any
    ) -> None:
        super().__init__(rate_hz, **kwargs)
        self.draws = draws
        self.per_batch = per_batch
        self.seed = seed
        self.generator = torch.Generator().manual_seed(seed)
        zeros = torch.zeros(self.num_steps, dtype=torch.float64)
        self.add_state("wide_sum", default=zeros.clone(), dist_reduce_fx="sum")

    def reset(self) -> None:
        """Clear the sums and reseed the draws, so every test pass draws the same points."""
        super().reset()
        self.generator.manual_seed(self.seed)

    def update(self, traj: Tensor, log_w: Tensor, fut: Tensor, fut_mask: Tensor) -> None:
        """Accumulate ``traj [B, M, T_f, 5]`` with mode log-weights ``log_w [B, M]`` against
        ``fut [B, T_f, 2]``."""
        keep = slice(0, self.per_batch)
        traj, log_w, fut, fut_mask = traj[keep], log_w[keep], fut[keep], fut_mask[keep]
        b, _, t_f, _ = traj.shape
        shape = (b, self.draws, t_f)
        cdf = log_w.softmax(-1).cumsum(-1).cpu()
        u = torch.rand(b, self.draws * t_f, generator=self.generator)
        pick = torch.searchsorted(cdf, u).clamp(max=cdf.shape[-1] - 1).view(shape)
        rows = torch.arange(b)[:, None, None]
        modes = traj[rows, pick.to(traj.device), torch.arange(t_f, device=traj.device)]
        eps = torch.randn(*shape, 2, generator=self.generator).to(traj)
        mu, sigma, rho = modes[..., :2], modes[..., 2:4], modes[..., 4]
        across = rho * eps[..., 0] + (1 - rho.square()).sqrt() * eps[..., 1]
        drawn = mixture_log_density(
            traj, log_w, torch.stack((eps[..., 0], across), -1) * sigma + mu
        )
        truth = mixture_log_density(traj, log_w, fut.to(traj.dtype)[:, None])[:, 0]
        masses = torch.tensor([1.0 - ELLIPSE_NOMINAL[1], 1.0 - ELLIPSE_NOMINAL[2]]).to(drawn)
        levels = torch.quantile(drawn, masses, dim=1)
        self._accumulate((truth >= levels[0]).to(torch.float64), fut_mask)
        mask = fut_mask.bool()
        self.wide_sum += torch.where(mask, (truth >= levels[1]).double(), 0.0).sum(dim=0)

    def compute(self) -> dict[str, Tensor]:
        out = {}
        for name, sums in (
            ("mixture_cover1sigma", self.value_sum),
            ("mixture_cover2sigma", self.wide_sum),
        ):
            out[name] = sums.sum() / self.count.sum()
            out.update(self._at_horizons(sums / self.count, name))
        return out


class SampleADE(Metric):
    """Every scored sample's ADE, in the order the samples came (``compute()``: ``[S]``; NaN for a
    sample with no valid step), so that a report picks its scenes from the test pass itself."""

    full_state_update = False
    higher_is_better = False

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.add_state("ade", default=[], dist_reduce_fx="cat")

    def update(self, pred: Tensor, fut: Tensor, fut_mask: Tensor) -> None:
        """Keep the ADE of each sample of ``pred [B,T_f,2]`` against ``fut`` over ``fut_mask``."""
        _check_traj(pred, fut, fut_mask)
        ade, _, valid = _displacements(pred, fut, fut_mask)
        self.ade.append(torch.where(valid, ade, torch.nan))

    def compute(self) -> Tensor:
        """The ADE of every sample so far."""
        if isinstance(self.ade, list) and not self.ade:  # nothing scored (a list until synced)
            return torch.zeros(0, dtype=torch.float64)
        return dim_zero_cat(self.ade)


class ADEFDE(Metric):
    """ADE and FDE over samples with at least one valid future step.

    ADE of a sample is its mean displacement over its valid steps; FDE is its displacement at
    its last valid step (the final horizon when that is observed). Both are averaged over
    samples; samples with no valid step are skipped. ``compute()`` returns ``{"ade", "fde"}``.
    """

    full_state_update = False
    higher_is_better = False

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        zero = torch.zeros((), dtype=torch.float64)
        self.add_state("ade_sum", default=zero.clone(), dist_reduce_fx="sum")
        self.add_state("fde_sum", default=zero.clone(), dist_reduce_fx="sum")
        self.add_state("count", default=zero.clone(), dist_reduce_fx="sum")

    def update(self, pred: Tensor, fut: Tensor, fut_mask: Tensor) -> None:
        """Accumulate per-sample ADE/FDE of ``pred [B,T_f,2]`` against ``fut`` over ``fut_mask``."""
        _check_traj(pred, fut, fut_mask)
        ade, fde, valid = _displacements(pred, fut, fut_mask)
        self.ade_sum += ade[valid].sum()
        self.fde_sum += fde[valid].sum()
        self.count += valid.sum()

    def compute(self) -> dict[str, Tensor]:
        """Mean ADE and FDE."""
        return {"ade": self.ade_sum / self.count, "fde": self.fde_sum / self.count}


class PerTypeADEFDE(Metric):
    """ADE/FDE per agent-type group and their weighted sums WSADE/WSFDE (ApolloScape challenge).

    Per-sample ADE/FDE are as in ``ADEFDE``; a sample counts in the group holding its target's
    ``agent_type``, and types in no group (by default ``PAD`` and ``OTHER``) are unscored.
    ``compute()`` returns ``{"ade_<group>", "fde_<group>", ..., "wsade", "wsfde"}`` with
    WSADE = sum_g weights[g] * ADE_g (no renormalisation; a group without samples gives NaN).
    """

    full_state_update = False
    higher_is_better = False

    def __init__(
        self,
        type_groups: Mapping[str, Sequence[int]] = APOLLO_TYPE_GROUPS,
        weights: Mapping[str, float] = APOLLO_WEIGHTS,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        if not type_groups:
            raise ValueError("type_groups must not be empty")
        if set(weights) != set(type_groups):
            raise ValueError(
                f"weights {sorted(weights)} must name exactly the groups {sorted(type_groups)}"
            )
        codes = [int(c) for group in type_groups.values() for c in group]
        if len(codes) != len(set(codes)):
            raise ValueError(f"type_groups must be disjoint, got {dict(type_groups)}")
        self.group_names = tuple(type_groups)
        self.group_codes = tuple(tuple(int(c) for c in type_groups[g]) for g in self.group_names)
        self.register_buffer(
            "weights",
            torch.tensor([weights[g] for g in self.group_names], dtype=torch.float64),
            persistent=False,
        )
        zeros = torch.zeros(len(self.group_names), dtype=torch.float64)
        self.add_state("ade_sum", default=zeros.clone(), dist_reduce_fx="sum")
        self.add_state("fde_sum", default=zeros.clone(), dist_reduce_fx="sum")
        self.add_state("count", default=zeros.clone(), dist_reduce_fx="sum")

    def update(self, pred: Tensor, fut: Tensor, fut_mask: Tensor, agent_type: Tensor) -> None:
        """Accumulate per-group ADE/FDE; ``agent_type [B]`` is the target's type code."""
        _check_traj(pred, fut, fut_mask)
        if agent_type.shape != pred.shape[:1]:
            raise ValueError(
                f"agent_type must be the target's type [B] = [{pred.shape[0]}], "
                f"got {tuple(agent_type.shape)}"
            )
        ade, fde, valid = _displacements(pred, fut, fut_mask)
        member = (
            torch.stack(
                [
                    torch.isin(agent_type, torch.tensor(codes, device=agent_type.device))
                    for codes in self.group_codes
                ],
                dim=1,
            )
            & valid[:, None]
        )
        self.ade_sum += torch.where(member, ade[:, None], 0.0).sum(dim=0)
        self.fde_sum += torch.where(member, fde[:, None], 0.0).sum(dim=0)
        self.count += member.sum(dim=0)

    def compute(self) -> dict[str, Tensor]:
        """ADE/FDE per group, WSADE and WSFDE."""
        ade = self.ade_sum / self.count
        fde = self.fde_sum / self.count
        out: dict[str, Tensor] = {}
        for i, name in enumerate(self.group_names):
            out[f"ade_{name}"] = ade[i]
            out[f"fde_{name}"] = fde[i]
        out["wsade"] = (self.weights * ade).sum()
        out["wsfde"] = (self.weights * fde).sum()
        return out


class ManeuverAccuracy(MultitaskWrapper):
    """Lateral and longitudinal maneuver accuracy (fraction correct, micro average).

    Wraps two ``MulticlassAccuracy(num_classes=3, average="micro")``. Predictions are scores
    ``[B, n]`` (logits or probabilities; argmax is taken) or labels ``[B]``; targets are ``[B]``
    in the framework's classes. ``compute()`` returns ``{"lat_acc", "lon_acc"}``; ``kwargs`` go
    to both accuracies.

    The longitudinal head may have 3 classes (SafeCast) or 2 (CS-LSTM: normal, braking). Its
    class count is read from the scores' last axis, or is ``n_lon`` for label predictions;
    the 3-class targets are mapped onto it by ``lon_labels_for`` (2 classes: DECELERATE is
    braking, the rest normal), and 2-class scores are reduced to their argmax (micro accuracy
    is the fraction correct, whatever ``num_classes``).
    """

    def __init__(self, n_lon: int = len(LonManeuver), **kwargs: Any) -> None:
        if n_lon not in (2, len(LonManeuver)):
            raise ValueError(f"n_lon must be 2 or {len(LonManeuver)}, got {n_lon}")
        super().__init__(
            {
                "lat_acc": MulticlassAccuracy(len(LatManeuver), average="micro", **kwargs),
                "lon_acc": MulticlassAccuracy(len(LonManeuver), average="micro", **kwargs),
            }
        )
        self.n_lon = n_lon

    def _inputs(
        self, lat_pred: Tensor, lat_target: Tensor, lon_pred: Tensor, lon_target: Tensor
    ) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
        n_lon = lon_pred.shape[-1] if lon_pred.ndim == 2 else self.n_lon
        if n_lon not in (2, len(LonManeuver)):
            raise ValueError(f"lon_pred must have 2 or 3 classes, got {tuple(lon_pred.shape)}")
        for name, pred, target, n in (
            ("lat", lat_pred, lat_target, len(LatManeuver)),
            ("lon", lon_pred, lon_target, n_lon),
        ):
            if target.ndim != 1:
                raise ValueError(f"{name}_target must be [B], got {tuple(target.shape)}")
            if pred.shape not in (target.shape, (*target.shape, n)):
                raise ValueError(
                    f"{name}_pred must be [B] or [B, {n}] with B = {target.shape[0]}, "
                    f"got {tuple(pred.shape)}"
                )
        if n_lon != len(LonManeuver):
            lon_target = lon_labels_for(lon_target, n_lon)
            if lon_pred.ndim == 2:
                lon_pred = lon_pred.argmax(-1)
        return {"lat_acc": lat_pred, "lon_acc": lon_pred}, {
            "lat_acc": lat_target,
            "lon_acc": lon_target,
        }

    def update(  # type: ignore[override]
        self, lat_pred: Tensor, lat_target: Tensor, lon_pred: Tensor, lon_target: Tensor
    ) -> None:
        """Accumulate correct lateral and longitudinal predictions."""
        super().update(*self._inputs(lat_pred, lat_target, lon_pred, lon_target))

    def forward(  # type: ignore[override]
        self, lat_pred: Tensor, lat_target: Tensor, lon_pred: Tensor, lon_target: Tensor
    ) -> dict[str, Tensor]:
        """Accumulate and return the accuracies of this batch alone."""
        return super().forward(*self._inputs(lat_pred, lat_target, lon_pred, lon_target))


class _StepRate(Metric):
    """Fraction of scored future steps at which an event happens to the forecast target and, as
    the reference, to its true future: ``compute()`` gives ``{name: …, name + "_true": …}``."""

    full_state_update = False
    higher_is_better = False
    name = ""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        zero = torch.zeros((), dtype=torch.float64)
        self.add_state("predicted", default=zero.clone(), dist_reduce_fx="sum")
        self.add_state("true", default=zero.clone(), dist_reduce_fx="sum")
        self.add_state("steps", default=zero.clone(), dist_reduce_fx="sum")

    def _accumulate(self, predicted: Tensor, true: Tensor, scored: Tensor) -> None:
        """Add the events ``[B, T_f]`` of the forecast and the truth at the ``scored`` steps."""
        self.predicted += (predicted & scored).sum()
        self.true += (true & scored).sum()
        self.steps += scored.sum()

    def compute(self) -> dict[str, Tensor]:
        steps = self.steps.clamp(min=1.0)
        return {self.name: self.predicted / steps, f"{self.name}_true": self.true / steps}


class CollisionRate(_StepRate):
    """Fraction of the target's valid future steps at which its box at the forecast position
    overlaps another agent's box at its true future position (``safety.collisions``), beside
    the same fraction for the true future (``compute()``: ``{"collision", "collision_true"}``).

    Only targets of known size count (``agent_size``: NGSIM/SUMO, highD and ApolloScape carry
    it; the CS-LSTM ``.mat`` layouts do not). Batches without sizes are skipped.
    """

    name = "collision"

    def update(self, pred: Tensor, batch: Mapping[str, Tensor]) -> None:
        """Accumulate the collisions of ``pred [B, T_f, 2]`` and of ``batch["fut"]``."""
        if "agent_size" not in batch or "agents_fut" not in batch:
            return
        mask = batch["fut_mask"].bool() & (batch["agent_size"][:, :1, :2] > 0).all(-1)
        predicted = colliding_steps(pred, torch.ones_like(mask), batch)
        self._accumulate(predicted, colliding_steps(batch["fut"].to(pred.dtype), mask, batch), mask)


class RSSViolationRate(_StepRate):
    """Fraction of valid future steps at which the forecast target is in an RSS-dangerous
    situation (closer than the safe distance longitudinally and laterally) with another agent's
    true future position (``safety.violations``), beside the same fraction for the true future
    (``compute()``: ``{"rss_violation", "rss_violation_true"}``).

    A step counts where the target's future and the step before it are observed (the true
    velocity needs both). Batches without ``agents_fut`` are skipped.
    """

    name = "rss_violation"

    def __init__(self, dt: float, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.dt = dt

    def update(self, pred: Tensor, batch: Mapping[str, Tensor], params: RSSParams) -> None:
        """Accumulate the violations of ``pred [B, T_f, 2]`` and of ``batch["fut"]``."""
        if "agents_fut" not in batch:
            return
        mask = batch["fut_mask"].bool()
        valid = mask & torch.cat((torch.ones_like(mask[:, :1]), mask[:, :-1]), 1)
        predicted = violated_steps(pred, batch, params, self.dt)
        true = violated_steps(batch["fut"].to(pred.dtype), batch, params, self.dt)
        self._accumulate(predicted, true, valid)


class ForecastMetrics(MetricCollection):
    """Every metric of one evaluation stage as one ``MetricCollection`` with one update call,
    ``update(forecast, batch, rss)``.

    The collection derives the shared inputs once — the ``point`` forecast (``pred``), the
    batch's ``fut``/``fut_mask``/target ``agent_type``, and with ``distribution`` the mixture
    NLL, the most probable mode, the mode weights and the maneuver logits — and each member
    takes the ones its ``update`` names (torchmetrics' keyword filtering). Members: RMSE per
    horizon, ADE/FDE, RSS-violation and collision rates, per-type ADE/FDE and WSADE
    (``per_type``); with ``distribution`` (the network's own forecasts; not the kinematic
    references) the NLL, 1σ/2σ ellipse coverage, maneuver accuracy (scored only for forecasts
    with maneuver heads) and, with ``mixture`` (test), the Monte Carlo mixture coverage.
    ``compute()`` is one flat ``{name: value}`` dict, keys prefixed by the collection's
    ``prefix``.
    """

    def __init__(
        self,
        rate_hz: float,
        horizons_s: Sequence[float],
        t_f: int,
        per_type: bool = False,
        distribution: bool = True,
        mixture: bool = False,
        point: PointForecast = "mode",
        prefix: str = "",
    ) -> None:
        check_horizons(horizons_s, rate_hz, t_f)
        steps = {"horizons_s": tuple(horizons_s), "num_steps": t_f}
        metrics: dict[str, Metric] = {
            "rmse": HorizonRMSE(rate_hz, **steps),
            "adefde": ADEFDE(),
            "rss": RSSViolationRate(dt=1.0 / rate_hz),
            "collision": CollisionRate(),
        }
        if per_type:
            metrics["per_type"] = PerTypeADEFDE()
        if distribution:
            metrics["nll"] = MeanNLL(rate_hz, **steps)
            for k in ELLIPSE_NOMINAL:
                metrics[f"cover{k}"] = EllipseCoverage(rate_hz, k, **steps)
            metrics["maneuver"] = ManeuverAccuracy()
        if mixture:
            metrics["mixture"] = MixtureCoverage(rate_hz, **steps)
        super().__init__(metrics, prefix=prefix or None, compute_groups=False)
        self.point = point

    def update(  # type: ignore[override]
        self, forecast: Forecast, batch: Mapping[str, Tensor], rss: RSSParams
    ) -> None:
        """Score ``forecast`` against ``batch`` (RSS safe distances from ``rss``)."""
        fut, fut_mask = batch["fut"], batch["fut_mask"]
        inputs: dict[str, Any] = {
            "pred": forecast.point(self.point), "fut": fut, "fut_mask": fut_mask,
            "batch": batch, "params": rss, "agent_type": batch["agent_type"][:, 0],
        }  # fmt: skip
        if "nll" in self:
            inputs.update(
                nll=forecast.nll(fut), mode=forecast.most_probable(), traj=forecast.traj,
                log_w=forecast.mode_log_probs(), lat_pred=forecast.lat_logits,
                lat_target=batch["lat_maneuver"], lon_pred=forecast.lon_logits,
                lon_target=batch["lon_maneuver"],
            )  # fmt: skip
        for name, metric in self.items(keep_base=True, copy_state=False):
            if name != "maneuver" or forecast.multimodal:
                metric.update(**metric._filter_kwargs(**inputs))

    def compute(self) -> dict[str, Tensor]:
        """Every member's values that were updated, flat, keys prefixed."""
        values: dict[str, Tensor] = {}
        for metric in self.values(copy_state=False):
            if metric.update_called:
                values.update(metric.compute())
        return {f"{self.prefix or ''}{key}": value for key, value in values.items()}
