"""Experiment configs shrunk for tests: one 60 s SUMO recording, or the shared ApolloScape
files, with a few hundred samples and 1 epoch; outputs under the test's folder. Each is the
experiment config as the CLI's own parser resolves it, then shrunk."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml

from safecast.training.cli import parsed_config

REPO = Path(__file__).resolve().parents[1]
APOLLO = REPO.parent / "shared" / "data" / "apolloscape" / "prediction_train"
US101 = REPO.parent / "shared" / "data" / "ngsim_us101"


def _shrunk(name: str, root: Path, trainer: dict[str, Any]) -> dict[str, Any]:
    """``experiments/<name>.yaml`` with outputs in ``root/out`` (its loggers included),
    its checkpoint callbacks only, 1 epoch unless ``trainer`` says otherwise."""
    cfg = parsed_config(["--config", str(REPO / "experiments" / f"{name}.yaml")]).as_dict()
    cfg.pop("config", None)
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
    return cfg


def _write(cfg: dict[str, Any], path: Path) -> Path:
    # through JSON: the constrained types (PositiveFloat, ...) become plain numbers
    path.write_text(yaml.safe_dump(json.loads(json.dumps(cfg))))
    return path


def write_tiny_config(root: Path, cache_dir: Path, **trainer: Any) -> Path:
    """The SUMO config on one 60 s recording; returns its path."""
    cfg = _shrunk("sumo", root, trainer)
    cfg["data"]["init_args"].update(
        seeds=[1], duration_s=60.0, warmup_s=60.0, progress=False, batch_size=32,
        cache_dir=str(cache_dir), max_samples={"train": 128, "val": 64, "test": 96},
    )  # fmt: skip
    return _write(cfg, root / "tiny.yaml")


def tiny_cache(config: Path) -> Path:
    """The cache folder of a tiny config (shared, so nothing is simulated twice)."""
    return Path(yaml.safe_load(config.read_text())["data"]["init_args"]["cache_dir"])


def fresh_tiny_config(config: Path, root: Path) -> Path:
    """The tiny SUMO config with its outputs in the empty folder ``root``, the cache of
    ``config`` shared."""
    return write_tiny_config(root, tiny_cache(config))


def write_tiny_apollo_config(root: Path, cache_dir: Path, **trainer: Any) -> Path:
    """The ApolloScape config on the shared files, CSV logger only; returns its path."""
    cfg = _shrunk("apolloscape", root, trainer)
    cfg["trainer"]["logger"] = [
        lg for lg in cfg["trainer"]["logger"] if lg["class_path"].endswith("CSVLogger")
    ]
    cfg["data"]["init_args"].update(
        paths=[str(APOLLO)], batch_size=32, cache_dir=str(cache_dir),
        max_samples={"train": 256, "val": 64, "test": 256},
    )  # fmt: skip
    return _write(cfg, root / "tiny-apollo.yaml")
