"""Training losses and the mixture NLL (paper "Training Details": MSE, then MSE augmented with NLL).

Every loss takes a boolean mask and ignores masked entries exactly (they are selected out with
``torch.where``, not multiplied by a weight, so even non-finite values there do not reach the
result). Ground-truth maneuvers select the mode the loss reads (``Forecast.maneuver_mode``);
in training the network is also given them so it decodes only that mode.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from safecast.core.forecast import Forecast, lon_labels_for
from safecast.core.gaussian import bivariate_nll


def masked_mean(values: Tensor, mask: Tensor) -> Tensor:
    """Mean of ``values`` over ``mask`` (same shape); 0 when nothing is valid."""
    mask = mask.bool()
    picked = torch.where(mask, values, values.new_zeros(()))
    return picked.sum() / mask.sum().clamp(min=1)


def masked_mse(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Mean over valid steps of the squared Euclidean error of ``pred[..., :2]`` (``pred`` may
    carry the Gaussian parameters) to ``target [..., 2]``; ``mask [...]``."""
    return masked_mean((pred[..., :2] - target).square().sum(-1), mask)


def masked_nll(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Mean over valid steps of ``bivariate_nll``."""
    return masked_mean(bivariate_nll(pred, target), mask)


def maneuver_ce(out: Forecast, lat: Tensor, lon: Tensor) -> Tensor:
    """Lateral + longitudinal cross-entropy, averaged over the samples; 0 under ablation D.
    Longitudinal labels go through ``lon_labels_for``."""
    if out.lat_logits is None or out.lon_logits is None:
        return out.traj.new_zeros(())
    lon = lon_labels_for(lon, out.n_lon)
    ce = F.cross_entropy(out.lat_logits, lat.long(), reduction="none") + F.cross_entropy(
        out.lon_logits, lon, reduction="none"
    )
    return ce.mean()


def forecast_loss(
    out: Forecast, batch: dict[str, Tensor], nll: bool = True, ce_weight: float = 1.0
) -> dict[str, Tensor]:
    """Training loss on the ground-truth mode: masked MSE (pre-training, ``nll=False``) or
    masked NLL (Eq. for P(Y|X)), plus ``ce_weight`` × maneuver cross-entropy. Returns
    ``{"loss", "traj", "ce"}``."""
    mode = out.maneuver_mode(batch["lat_maneuver"], batch["lon_maneuver"])
    fut, fut_mask = batch["fut"].to(mode.dtype), batch["fut_mask"]
    traj = (masked_nll if nll else masked_mse)(mode, fut, fut_mask)
    ce = maneuver_ce(out, batch["lat_maneuver"], batch["lon_maneuver"])
    return {"loss": traj + ce_weight * ce, "traj": traj, "ce": ce}
