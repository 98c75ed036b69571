"""Composed experiment configs: every dataset config includes ``experiments/base.yaml`` and the
output paths follow ``trainer.default_root_dir`` wherever it is set."""

from __future__ import annotations

from pathlib import Path

import pytest
from lightning.pytorch.callbacks import ModelCheckpoint
from omegaconf import OmegaConf

from safecast.training.cli import parsed_config
from tests.tiny_config import REPO

DATASETS = ("sumo", "ngsim", "highd", "mocad", "apolloscape", "sim2real")


@pytest.mark.parametrize("name", DATASETS)
def test_dataset_config_includes_base_and_moves_every_path(name: str, tmp_path: Path) -> None:
    from safecast.training.cli import lightning_cli

    config = REPO / "experiments" / f"{name}.yaml"
    assert OmegaConf.load(config)["config"] == "base.yaml"
    cli = lightning_cli(["--config", str(config), "--trainer.default_root_dir", str(tmp_path)],
                        run=False)  # fmt: skip
    trainer = cli.trainer
    assert {Path(lg.save_dir) for lg in trainer.loggers} == {tmp_path}
    checkpoints = [cb for cb in trainer.callbacks if isinstance(cb, ModelCheckpoint)]
    assert len(checkpoints) == 2
    assert {Path(cb.dirpath) for cb in checkpoints} == {tmp_path / "checkpoints"}
    monitor, mode = {"apolloscape": ("val/wsade", "min"), "sim2real": ("epoch", "max")}.get(
        name, ("val/rmse_avg", "min")
    )
    assert (checkpoints[0].monitor, checkpoints[0].mode) == (monitor, mode)
    assert trainer.gradient_clip_val == 1.0


def test_overlay_configs_merge_over_the_dataset_config() -> None:
    merged = parsed_config([
        "--config", str(REPO / "experiments" / "sumo.yaml"),
        "--config", str(REPO / "experiments" / "quick.yaml"), "--seed_everything", "3",
    ])  # fmt: skip
    assert merged.seed_everything == 3
    assert merged.trainer.max_epochs == 5 and merged.trainer.gradient_clip_val == 1.0
    assert merged.trainer.logger[0].init_args.save_dir == "outputs/sumo"
