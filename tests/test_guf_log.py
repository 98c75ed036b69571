"""The GUF noise log (``GUFNoiseLog``): σ per feature and module in the training logs."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from safecast.models.safecast import SafeCast, SafeCastConfig, guf_blocks
from safecast.training.cli import lightning_cli
from tests.tiny_config import write_tiny_config


def test_guf_blocks_name_every_noisy_gat() -> None:
    full = [name for name, _, _ in guf_blocks(SafeCast(SafeCastConfig()))]
    assert full == ["intention GAT", "safety GAT"]
    assert [n for n, _, _ in guf_blocks(SafeCast(SafeCastConfig(variant="small")))] == [
        "merged GAT (small)"
    ]
    assert guf_blocks(SafeCast(SafeCastConfig(ablation="F"))) == []


@pytest.mark.slow
def test_sigma_of_every_feature_is_logged_each_epoch(tmp_path: Path, sumo_cache: Path) -> None:
    config = write_tiny_config(tmp_path, sumo_cache, max_epochs=2)
    lightning_cli(["fit", "--config", str(config), "--trainer.logger", "CSVLogger",
                   f"--trainer.logger.save_dir={tmp_path}",
                   "--trainer.callbacks+=safecast.training.callbacks.GUFNoiseLog"])  # fmt: skip
    rows = list(csv.DictReader(next(tmp_path.glob("lightning_logs/version_*/metrics.csv")).open()))
    logged = [r for r in rows if r.get("guf/intention/sigma_vx")]
    assert len(logged) == 2  # one row per epoch
    assert {"guf/safety/sigma_d_lon_max", "guf/intention/mu"} <= set(rows[0])
    first, last = (float(r["guf/intention/sigma_vx"]) for r in (logged[0], logged[-1]))
    assert first != last and 0.0 < last < 1.0  # σ is trained (from 0.1)
