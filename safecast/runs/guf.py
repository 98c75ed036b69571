"""What drives the learned GUF noise (paper Eq. GUF): the gradient of the training objective
(NLL + maneuver cross-entropy) with respect to each ``log σ_i``, measured on training batches
with noise and dropout on. A positive mean pushes that σ down under gradient descent, a
negative one up; nothing in the objective but the loss itself acts on σ (no prior or entropy
term), so this gradient is the whole story of where σ goes.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from safecast.models.safecast import guf_blocks
from safecast.reporting.figures import guf_history
from safecast.training import losses
from safecast.training.fingerprint import code_version, machine
from safecast.training.module import SafeCastModule


@dataclass(frozen=True)
class NoiseGradient:
    """One feature's σ and the mean and standard error of ``∂L/∂log σ`` over batches."""

    block: str
    feature: str
    sigma: float
    mean: float
    sem: float


def guf_gradients(
    module: SafeCastModule, batches: Iterable[dict[str, Tensor]], seed: int = 0, nll: bool = True
) -> list[NoiseGradient]:
    """``∂L/∂log σ_i`` of the training objective on ``batches`` — NLL + maneuver loss, or with
    ``nll=False`` the MSE of pre-training (``model.pretrain_epochs``) — in training mode (noise
    and dropout on; ``seed`` fixes their draws)."""
    blocks = guf_blocks(module.net)
    if not blocks:
        raise ValueError("this network has no GUF noise (ablation F or CS-LSTM)")
    torch.manual_seed(seed)
    module.train()
    grads: list[list[np.ndarray]] = [[] for _ in blocks]
    for batch in batches:
        module.zero_grad(set_to_none=True)
        out = module.net(batch, (batch["lat_maneuver"], batch["lon_maneuver"]))
        parts = losses.forecast_loss(out, batch, nll=nll, ce_weight=module.hparams.maneuver_weight)
        parts["loss"].backward()
        for k, (_, guf, _) in enumerate(blocks):
            grads[k].append(guf.log_sigma.grad.detach().numpy().copy())
    rows = []
    for (name, guf, features), values in zip(blocks, grads, strict=True):
        stacked = np.stack(values)
        means = stacked.mean(0)
        sem = stacked.std(0, ddof=1) / np.sqrt(len(stacked)) if len(stacked) > 1 else 0 * means
        sigma = guf.sigma.detach().tolist()
        rows += [
            NoiseGradient(name, feature, sigma[i], float(means[i]), float(sem[i]))
            for i, feature in enumerate(features)
        ]
    return rows


def gradient_record(
    rows: Sequence[NoiseGradient], batches: int, objective: str, command: str, checkpoint: str
) -> dict[str, Any]:
    """The gradients as a record (``guf_gradient_<objective>.json``, tabled by
    ``reporting.tables.gradient_markdown``): the objective, batches, command and checkpoint,
    one row per feature, the code and the machine."""
    return {
        "objective": objective, "batches": batches, "command": command, "checkpoint": checkpoint,
        "rows": [asdict(r) for r in rows], "code": code_version(), "machine": machine(),
    }  # fmt: skip


def write_gradient_record(folder: Path, record: dict[str, Any]) -> Path:
    """Write ``gradient_record``'s ``record`` as ``folder/guf_gradient_<objective>.json``."""
    path = folder / f"guf_gradient_{record['objective'].lower()}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=2) + "\n")
    return path


def guf_record(net: torch.nn.Module, logs: Sequence[Path]) -> dict[str, Any]:
    """What the GUF noise learned, for a run's ``results.json``: per GAT with noise (``intention``,
    ``safety``, ``merged``), the initial σ, the tested weights' ``mu`` and ``sigma`` per input
    feature, and ``sigma_per_epoch`` per feature from the run's CSV ``logs`` (``GUFNoiseLog``;
    a list indexed by epoch). Empty without GUF (ablation F, CS-LSTM)."""
    history = guf_history(logs)
    sigma_init = getattr(getattr(net, "config", None), "guf_sigma_init", None)
    record: dict[str, Any] = {}
    for name, guf, features in guf_blocks(net):
        block = name.split()[0]
        series = history.get(block, {})
        per_epoch = {}
        for feature in features:
            values = series.get(f"sigma_{feature.replace(' ', '_')}", {})
            per_epoch[feature] = [values[e] for e in sorted(values)]
        record[block] = {
            "sigma_init": sigma_init,
            "mu": float(guf.mu.detach()),
            "sigma": dict(zip(features, guf.sigma.detach().tolist(), strict=True)),
            "sigma_per_epoch": per_epoch,
        }
    return record
