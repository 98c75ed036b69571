"""The GUF noise log (``GUFNoiseLog``): σ per feature and module in the training logs."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
import torch

from safecast.models.safecast import INTENTION_FEATURES, SafeCast, SafeCastConfig, guf_blocks
from safecast.reporting.figures import guf_history, guf_history_figure, run_csv_logs
from safecast.runs.guf import guf_record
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


def _log(path: Path, rows: list[dict[str, str]]) -> Path:
    path.parent.mkdir(parents=True)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, ["epoch", "step", "train/loss", *GUF_COLUMNS])
        writer.writeheader()
        writer.writerows(rows)
    return path


GUF_COLUMNS = ("guf/intention/mu", "guf/intention/sigma_vx", "guf/safety/sigma_d_lon_max")


def test_guf_history_of_a_resumed_run_and_its_figure(tmp_path: Path) -> None:
    def row(epoch: int, sigma: float) -> dict[str, str]:
        values = dict.fromkeys(GUF_COLUMNS, str(sigma))
        return {"epoch": str(epoch), "step": str(10 * epoch), **values}

    loss_only = {"epoch": "0", "step": "3", "train/loss": "1.5"}
    _log(tmp_path / "csv/version_0/metrics.csv", [loss_only, row(0, 0.1), row(1, 0.09)])
    _log(tmp_path / "csv/version_10/metrics.csv", [row(1, 0.08), row(2, 0.07)])
    _log(tmp_path / "csv/version_2/metrics.csv", [row(1, 0.085)])
    logs = run_csv_logs(tmp_path)
    assert [log.parent.name for log in logs] == ["version_0", "version_2", "version_10"]
    history = guf_history(logs)
    assert history["intention"]["sigma_vx"] == {0: 0.1, 1: 0.08, 2: 0.07}  # the last start wins
    assert set(history) == {"intention", "safety"} and "mu" in history["intention"]
    path = guf_history_figure(logs, tmp_path / "guf_history.png")
    assert path is not None and path.stat().st_size > 5000
    no_guf = _log(tmp_path / "other/csv/version_0/metrics.csv", [loss_only])
    assert guf_history_figure([no_guf], tmp_path / "none.png") is None
    assert not (tmp_path / "none.png").exists()


def test_the_record_holds_the_tested_sigma_and_its_history(tmp_path: Path) -> None:
    net = SafeCast(SafeCastConfig(guf_sigma_init=0.2))
    with torch.no_grad():
        net.intention_gat.guf.log_sigma[2] = math.log(0.05)  # vx
    rows = [
        {"epoch": str(e), "step": str(e), **dict.fromkeys(GUF_COLUMNS, str(0.2 - 0.01 * e))}
        for e in (1, 0, 2)
    ]
    record = guf_record(net, [_log(tmp_path / "csv/version_0/metrics.csv", rows)])
    assert set(record) == {"intention", "safety"}
    intention = record["intention"]
    assert intention["sigma_init"] == 0.2 and intention["mu"] == 0.0
    assert list(intention["sigma"]) == list(INTENTION_FEATURES)
    assert intention["sigma"]["vx"] == pytest.approx(0.05) and intention["sigma"]["x"] == (
        pytest.approx(0.2)
    )
    assert intention["sigma_per_epoch"]["vx"] == pytest.approx([0.2, 0.19, 0.18])  # by epoch
    assert intention["sigma_per_epoch"]["x"] == []  # not in the log
    assert record["safety"]["sigma_per_epoch"]["d_lon_max"] == pytest.approx([0.2, 0.19, 0.18])
    assert guf_record(SafeCast(SafeCastConfig(ablation="F")), []) == {}
