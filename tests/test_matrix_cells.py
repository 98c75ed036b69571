"""Matrix cells without training: how a cell is configured and guarded."""

from __future__ import annotations

from pathlib import Path

import yaml
from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger, WandbLogger

from safecast.trainer_cli import RunLabels, lightning_cli
from tests.tiny_config import write_tiny_config


def test_cell_loggers_keep_their_options_with_the_cells_folder_and_group(tmp_path: Path) -> None:
    config = write_tiny_config(tmp_path, tmp_path / "cache")
    cfg = yaml.safe_load(config.read_text())
    for logger in cfg["trainer"]["logger"]:
        if logger["class_path"].endswith("WandbLogger"):
            logger["init_args"].update(project="my-project", tags=["mine"])
        if logger["class_path"].endswith("TensorBoardLogger"):
            logger["init_args"].update(name="tb", default_hp_metric=False)
    config.write_text(yaml.safe_dump(cfg))
    folder = tmp_path / "matrix" / "G" / "seed0"
    labels = RunLabels(str(folder), "ablation-matrix", "G-seed0", ("G", "seed0"))
    cli = lightning_cli(["--config", str(config)], run=False, labels=labels)
    loggers = {type(lg): lg for lg in cli.trainer.loggers}
    wandb = loggers[WandbLogger]
    assert wandb._wandb_init["project"] == "my-project"
    assert wandb._wandb_init["group"] == "ablation-matrix"
    assert wandb._wandb_init["name"] == "G-seed0"
    assert wandb._wandb_init["tags"] == ["mine", "G", "seed0"]
    assert Path(wandb.save_dir) == folder
    tensorboard = loggers[TensorBoardLogger]
    assert tensorboard.name == "tb" and tensorboard._default_hp_metric is False
    assert Path(tensorboard.save_dir) == folder
    assert Path(loggers[CSVLogger].save_dir) == folder
