"""Training losses and the mixture NLL (paper "Training Details": MSE, then MSE augmented with NLL).

Every loss takes a boolean mask and ignores masked entries exactly (they are selected out with
``torch.where``, not multiplied by a weight, so even non-finite values there do not reach the
result). Ground-truth maneuvers
select the decoded mode here, inside the loss: they never enter ``SafeCast.forward``.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from safecast.data.contract import NUM_AGENT_TYPES
from safecast.forecast import Forecast, lon_labels_for
from safecast.gaussian import bivariate_nll
from safecast.metrics import APOLLO_TYPE_GROUPS, APOLLO_WEIGHTS


def masked_mean(values: Tensor, mask: Tensor, weight: Tensor | None = None) -> Tensor:
    """Mean of ``values`` over ``mask`` (same shape); 0 when nothing is valid. ``weight``
    (broadcast to ``values``, e.g. ``[B, 1]`` per sample) makes it the weighted mean."""
    mask = mask.bool()
    picked = torch.where(mask, values, values.new_zeros(()))
    if weight is None:
        return picked.sum() / mask.sum().clamp(min=1)
    weight = torch.where(mask, weight.to(values.dtype).expand_as(values), values.new_zeros(()))
    return (picked * weight).sum() / weight.sum().clamp(min=1e-12)


def masked_mse(pred: Tensor, target: Tensor, mask: Tensor, weight: Tensor | None = None) -> Tensor:
    """Mean over valid steps of the squared Euclidean error of ``pred[..., :2]`` (``pred`` may
    carry the Gaussian parameters) to ``target [..., 2]``; ``mask [...]``."""
    return masked_mean((pred[..., :2] - target).square().sum(-1), mask, weight)


def masked_nll(pred: Tensor, target: Tensor, mask: Tensor, weight: Tensor | None = None) -> Tensor:
    """Mean over valid steps of ``bivariate_nll``."""
    return masked_mean(bivariate_nll(pred, target), mask, weight)


def maneuver_ce(
    out: Forecast,
    lat: Tensor,
    lon: Tensor,
    mask: Tensor | None = None,
    weight: Tensor | None = None,
) -> Tensor:
    """Lateral + longitudinal cross-entropy, averaged (``weight [B]``: weighted) over the samples
    in ``mask [B]`` (all by default); 0 under ablation D. Longitudinal labels go through
    ``lon_labels_for``."""
    if out.lat_logits is None or out.lon_logits is None:
        return out.traj.new_zeros(())
    lon = lon_labels_for(lon, out.n_lon)
    ce = F.cross_entropy(out.lat_logits, lat.long(), reduction="none") + F.cross_entropy(
        out.lon_logits, lon, reduction="none"
    )
    return masked_mean(ce, torch.ones_like(ce, dtype=torch.bool) if mask is None else mask, weight)


def forecast_loss(
    out: Forecast,
    batch: dict[str, Tensor],
    nll: bool = True,
    ce_weight: float = 1.0,
    type_weights: Tensor | None = None,
    mse_weight: float = 0.0,
) -> dict[str, Tensor]:
    """Training loss on the ground-truth mode: masked MSE (pre-training, ``nll=False``) or masked
    NLL plus ``mse_weight`` × masked MSE (the paper's "MSE augmented with NLL"; 0 = NLL alone),
    plus ``ce_weight`` × maneuver cross-entropy. ``type_weights [NUM_AGENT_TYPES]`` weighs
    each sample by its target's agent type. Returns ``{"loss", "traj", "ce"}``."""
    mode = out.maneuver_mode(batch["lat_maneuver"], batch["lon_maneuver"])
    fut, fut_mask = batch["fut"].to(mode.dtype), batch["fut_mask"]
    weight = None
    if type_weights is not None:
        weight = type_weights.to(mode.dtype)[batch["agent_type"][:, 0].long()]
    step_weight = None if weight is None else weight[:, None]
    traj = (masked_nll if nll else masked_mse)(mode, fut, fut_mask, step_weight)
    if nll and mse_weight > 0:
        traj = traj + mse_weight * masked_mse(mode, fut, fut_mask, step_weight)
    ce = maneuver_ce(out, batch["lat_maneuver"], batch["lon_maneuver"], weight=weight)
    return {"loss": traj + ce_weight * ce, "traj": traj, "ce": ce}


def benchmark_type_weights(target_types: np.ndarray) -> list[float]:
    """Per-``AgentType`` loss weights that make the mean training loss weigh each WSADE class
    (vehicle = small + big vehicles, pedestrian, bicycle) by its WSADE weight: class weight
    over the class's share of the training targets. Types outside the classes, and classes
    without training targets, get 0."""
    weights = [0.0] * NUM_AGENT_TYPES
    scored = np.isin(target_types, [t for codes in APOLLO_TYPE_GROUPS.values() for t in codes])
    total = max(int(scored.sum()), 1)
    for name, codes in APOLLO_TYPE_GROUPS.items():
        share = np.isin(target_types, codes).sum() / total
        for code in codes:
            weights[code] = float(APOLLO_WEIGHTS[name] / share) if share > 0 else 0.0
    return weights
