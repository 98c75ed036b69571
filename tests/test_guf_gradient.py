"""The GUF noise gradient (``safecast.runs.guf``): the sign of ∂L/∂log σ on training batches."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from safecast.models.safecast import SafeCastConfig
from safecast.reporting.tables import gradient_markdown
from safecast.runs.guf import gradient_record, guf_gradients, write_gradient_record
from tests.batch_factory import make_batch
from tests.module_factory import safecast_module


def _batch() -> dict:
    batch = make_batch(b=8)
    batch["lat_maneuver"] = torch.zeros(8, dtype=torch.long)
    batch["lon_maneuver"] = torch.zeros(8, dtype=torch.long)
    return batch


def test_every_noisy_feature_gets_a_gradient() -> None:
    module = safecast_module()
    rows = guf_gradients(module, [_batch(), _batch()])
    assert [r.block for r in rows].count("intention GAT") == 11
    assert [r.block for r in rows].count("safety GAT") == 4
    assert all(r.sigma == pytest.approx(0.1) and r.sem >= 0 for r in rows)
    assert any(r.mean != 0 for r in rows)
    mse = guf_gradients(module, [_batch()], nll=False)
    assert [r.mean for r in mse] != [r.mean for r in rows]
    records = [
        gradient_record(found, n, objective, "safecast guf-gradient", "a.ckpt")
        for found, n, objective in ((rows, 2, "NLL"), (mse, 1, "MSE"))
    ]
    text = gradient_markdown(records)
    assert text.startswith(
        "| module | feature | σ | ∂L/∂log σ, NLL (± s.e.) | ∂L/∂log σ, MSE (± s.e.) |"
    )
    first, second = rows[0], mse[0]
    assert (
        f"| intention GAT | x | 0.1000 | {first.mean:+.1e} ({first.sem:.1e}) | "
        f"{second.mean:+.1e} ({second.sem:.1e}) |"
    ) in text
    assert "Training batches: 2 (NLL), 1 (MSE)" in text
    records[1]["rows"][0]["sigma"] = 0.2
    with pytest.raises(ValueError, match="other features or σ, so not one checkpoint's"):
        gradient_markdown(records)


def test_the_gradient_record_is_written_per_objective(tmp_path: Path) -> None:
    rows = guf_gradients(safecast_module(), [_batch()], nll=False)
    record = gradient_record(rows, 1, "MSE", "safecast guf-gradient --mse true", "a.ckpt")
    path = write_gradient_record(tmp_path / "grad", record)
    assert path == tmp_path / "grad" / "guf_gradient_mse.json"
    stored = json.loads(path.read_text())
    assert stored["rows"][0] == {"block": "intention GAT", "feature": "x", "sigma": rows[0].sigma,
                                 "mean": rows[0].mean, "sem": rows[0].sem}  # fmt: skip
    assert stored["code"]["commit"] is not None and stored["machine"]["cpu"]


def test_a_network_without_noise_is_refused() -> None:
    with pytest.raises(ValueError, match="no GUF noise"):
        guf_gradients(safecast_module(SafeCastConfig(ablation="F")), [_batch()])
