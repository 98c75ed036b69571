"""Matrix cells without training: how a cell is configured and guarded."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger, WandbLogger

from safecast.cli import main
from safecast.core.errors import ConfigError
from safecast.reporting.records import METHODS, Cell
from safecast.runs.matrix_cell import RunLabels
from safecast.runs.matrix_lock import root_lock
from safecast.training.cli import lightning_cli
from tests.tiny_config import REPO, write_tiny_config


def test_cell_loggers_keep_their_options_with_the_cells_folder_and_group(
    tmp_path: Path, sumo_cache: Path
) -> None:
    config = write_tiny_config(tmp_path, sumo_cache)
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


def _fails(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    captured = capsys.readouterr()
    text = " ".join((captured.out + captured.err).split())
    assert "Traceback" not in text
    return text


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--seeds", ","], '"seeds": Does not validate'),
        (["--seeds", ","], "',': expected comma-separated integers >= 0"),
        (["--seeds=-1"], "'-1': expected comma-separated integers >= 0"),
        (["--seeds", "a,b"], "'a,b': expected comma-separated integers >= 0"),
        (["--methods", "G,Z"], "--methods: unknown ['Z']"),
        (["--rerun", "maybe"], "Parser key \"rerun\": Expected a <class 'bool'>. Got value: maybe"),
        (
            ["--trainer.default_root_dir"],
            "argument --trainer.default_root_dir: expected one argument",
        ),
    ],
)
def test_matrix_options_are_checked_up_front(
    options, message, tmp_path, sumo_cache, capsys
) -> None:
    config = write_tiny_config(tmp_path, sumo_cache)
    text = _fails(["ablation", "--config", str(config), *options], capsys)
    assert message in text
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("folds", "message"),
    [
        ("0", "--folds 0: expected an integer >= 2"),
        ("1", "--folds 1: expected an integer >= 2"),
        ("x", 'Parser key "folds": Does not validate against any of the Union subtypes'),
    ],
)
def test_kfold_needs_two_folds(folds, message, tmp_path: Path, sumo_cache: Path, capsys) -> None:
    config = write_tiny_config(tmp_path, sumo_cache)
    text = _fails(["kfold", "--config", str(config), "--folds", folds], capsys)
    assert message in text


def test_root_that_is_a_file_is_refused(tmp_path: Path, sumo_cache: Path, capsys) -> None:
    config = write_tiny_config(tmp_path, sumo_cache)
    (tmp_path / "file").write_text("")
    text = _fails(["ablation", "--config", str(config), "--root", str(tmp_path / "file")], capsys)
    assert "is a file; expected a matrix folder" in text


def test_help_lists_every_method(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["ablation", "--help"])
    text = capsys.readouterr().out
    assert all(key in text for key in METHODS)


@pytest.mark.parametrize(("method", "base"), [("ensemble2", "safecast"), ("G_ensemble2", "G")])
def test_an_ensemble_cell_averages_disjoint_seeds_of_its_base_method(method, base) -> None:
    """Seed ``s`` of a two-seed ensemble tests the base method's seeds ``2s`` and ``2s + 1``
    of the same fold, with the base method's options."""
    assert Cell(method, 1, 3, 5).members() == [Cell(base, 2, 3, 5), Cell(base, 3, 3, 5)]
    assert Cell(method, 0, 3, 5).options()[:-3] == Cell(base, 0, 3, 5).options()[:-3]
    assert Cell(base, 0, 3, 5).members() == []


def test_a_root_is_locked_while_a_matrix_runs(tmp_path: Path) -> None:
    in_use = re.escape(f"matrix {tmp_path} is in use by another matrix")
    with root_lock(tmp_path), pytest.raises(ConfigError, match=in_use), root_lock(tmp_path):
        pass
    with root_lock(tmp_path):  # released when the matrix ends
        pass
    holds = (f"import pathlib\nfrom safecast.runs.matrix_lock import root_lock\n"
             f"with root_lock(pathlib.Path({str(tmp_path)!r})):\n"
             "    print('held', flush=True)\n    input()")  # fmt: skip
    holder = subprocess.Popen([sys.executable, "-c", holds], cwd=REPO, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(ConfigError, match=in_use), root_lock(tmp_path):
            pass
    finally:
        holder.kill()
        holder.wait()
    with root_lock(tmp_path):  # a killed matrix's lock blocks nothing
        pass
