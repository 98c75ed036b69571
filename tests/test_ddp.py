"""Scale-out with Lightning: a 2-process DDP test (CPU, gloo) gives exactly the single-process
test metrics (the metrics' sum/count states are reduced across ranks), all but the Monte Carlo
mixture coverage, which only agrees within its sampling noise."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from safecast.cli import main
from safecast.training.cli import lightning_cli
from tests.tiny_config import REPO, write_tiny_config

pytestmark = pytest.mark.slow


def _csv_metrics(folder: Path) -> dict[str, float]:
    rows = list(csv.DictReader(next(folder.rglob("metrics.csv")).open()))
    return {
        k: float(v) for row in rows for k, v in row.items() if v and k.startswith(("test/", "cv"))
    }


def test_two_process_ddp_test_equals_single_process(tmp_path: Path, sumo_cache: Path) -> None:
    config = write_tiny_config(tmp_path, sumo_cache)
    main(["fit", "--config", str(config)])
    ckpt = str(next((tmp_path / "out" / "checkpoints").glob("last*.ckpt")))
    cli = lightning_cli(["--config", str(config), "--trainer.logger", "false"], run=False)
    single = cli.trainer.test(cli.model, datamodule=cli.datamodule, ckpt_path=ckpt)[0]
    assert cli.datamodule.datasets["test"].__len__() % 2 == 0  # no DistributedSampler padding
    command = [
        sys.executable, "-m", "safecast.cli", "test", "--config", str(config), "--ckpt_path", ckpt,
        "--trainer.strategy", "ddp", "--trainer.devices", "2", "--trainer.accelerator", "cpu",
        "--trainer.logger", "lightning.pytorch.loggers.CSVLogger",
        "--trainer.logger.save_dir", str(tmp_path / "ddp"),
    ]  # fmt: skip
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    ddp = _csv_metrics(tmp_path / "ddp")
    assert set(ddp) == set(single)
    for name, value in single.items():
        if name.startswith("test/mixture_cover"):
            # Monte Carlo: each rank draws its own points for its own batches' first samples.
            assert ddp[name] == pytest.approx(value, abs=0.05), name
            continue
        assert ddp[name] == pytest.approx(value, rel=1e-6, abs=1e-6), name


def test_two_process_predict_writes_every_sample_once(tmp_path: Path, sumo_cache: Path) -> None:
    """Under DDP each rank forecasts its share; rank 0 joins them into one predictions.npz
    holding every sample once, equal to the single-process file."""
    config = write_tiny_config(tmp_path, sumo_cache)
    main(["fit", "--config", str(config)])
    ckpt = str(next((tmp_path / "out" / "checkpoints").glob("last*.ckpt")))
    writer = ["--trainer.callbacks+=safecast.training.prediction.PredictionWriter"]
    main(["predict", "--config", str(config), "--ckpt_path", ckpt, *writer,
          f"--trainer.callbacks.output_dir={tmp_path / 'single'}"])  # fmt: skip
    command = [
        sys.executable, "-m", "safecast.cli", "predict", "--config", str(config), "--ckpt_path",
        ckpt, "--trainer.strategy", "ddp", "--trainer.devices", "2", "--trainer.accelerator",
        "cpu", "--trainer.logger", "false", *writer,
        f"--trainer.callbacks.output_dir={tmp_path / 'ddp'}",
    ]  # fmt: skip
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    single = np.load(tmp_path / "single" / "predictions.npz")
    ddp = np.load(tmp_path / "ddp" / "predictions.npz")
    order = np.lexsort(single["meta"].T[::-1])
    assert np.array_equal(ddp["meta"], single["meta"][order])
    np.testing.assert_allclose(ddp["traj_target"], single["traj_target"][order], atol=1e-5)
    assert not (tmp_path / "ddp" / ".shards").exists()
