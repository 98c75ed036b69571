"""experiments/sumo.yaml shrunk to one 60 s SUMO recording and a few hundred samples."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[1]


def write_tiny_config(root: Path, cache_dir: Path, **trainer: Any) -> Path:
    """A SUMO config under ``root`` (outputs in ``root/out``, CSV logger and checkpoints only,
    1 epoch unless ``trainer`` says otherwise); returns its path."""
    cfg = yaml.safe_load((REPO / "experiments" / "sumo.yaml").read_text())
    out = str(root / "out")
    cfg["trainer"].update(
        max_epochs=1, default_root_dir=out, log_every_n_steps=1, enable_model_summary=False
    )
    cfg["trainer"].update(trainer)
    for logger in cfg["trainer"]["logger"]:
        logger["init_args"]["save_dir"] = out
    cfg["trainer"]["callbacks"] = [
        cb for cb in cfg["trainer"]["callbacks"] if cb["class_path"].endswith("ModelCheckpoint")
    ]
    for callback in cfg["trainer"]["callbacks"]:
        callback["init_args"]["dirpath"] = f"{out}/checkpoints"
    cfg["model"]["pretrain_epochs"] = 1
    cfg["data"]["init_args"].update(
        seeds=[1], duration_s=60.0, warmup_s=60.0, progress=False, batch_size=32,
        cache_dir=str(cache_dir), max_samples={"train": 128, "val": 64, "test": 96},
    )  # fmt: skip
    path = root / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


APOLLO = REPO.parent / "shared" / "data" / "apolloscape" / "prediction_train"


def write_tiny_apollo_config(root: Path, cache_dir: Path, **trainer: Any) -> Path:
    """experiments/apolloscape.yaml on the shared files with a few hundred training samples."""
    cfg = yaml.safe_load((REPO / "experiments" / "apolloscape.yaml").read_text())
    out = str(root / "out")
    cfg["trainer"].update(
        max_epochs=1, default_root_dir=out, log_every_n_steps=1, enable_model_summary=False
    )
    cfg["trainer"].update(trainer)
    cfg["trainer"]["logger"] = [
        {"class_path": "lightning.pytorch.loggers.CSVLogger", "init_args": {"save_dir": out}}
    ]
    cfg["trainer"]["callbacks"] = [
        cb for cb in cfg["trainer"]["callbacks"] if cb["class_path"].endswith("ModelCheckpoint")
    ]
    for callback in cfg["trainer"]["callbacks"]:
        callback["init_args"]["dirpath"] = f"{out}/checkpoints"
    cfg["model"]["pretrain_epochs"] = 1
    cfg["data"]["init_args"].update(
        paths=[str(APOLLO)], batch_size=32, cache_dir=str(cache_dir),
        max_samples={"train": 256, "val": 64, "test": 256},
    )  # fmt: skip
    path = root / "tiny-apollo.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path
