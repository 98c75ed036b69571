"""A stopped command says what was lost (issue: "Nothing lost, nothing silent", training
guards): SIGTERM and Ctrl-C name the last checkpoint to resume from, and Ctrl-C anywhere in
``safecast`` exits 130 with one line."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.trainer.states import TrainerFn
from lightning.pytorch.utilities.exceptions import SIGTERMException

from safecast.cli import main
from safecast.core.errors import ConfigError
from safecast.training.callbacks import InterruptReport
from tests.tiny_config import REPO


def _fitting_trainer(folder: Path) -> SimpleNamespace:
    """What ``InterruptReport`` reads of a trainer fitting in epoch 1 with a best and a last
    checkpoint in ``folder``."""
    (folder / "best-epoch=00.ckpt").write_text("")
    (folder / "last.ckpt").write_text("")
    best = ModelCheckpoint(dirpath=folder, filename="best-{epoch:02d}", monitor="val/rmse_avg")
    best.best_model_path = str(folder / "best-epoch=00.ckpt")
    last = ModelCheckpoint(dirpath=folder, filename="last")
    last.best_model_path = str(folder / "last.ckpt")
    return SimpleNamespace(
        checkpoint_callbacks=[best, last], state=SimpleNamespace(fn=TrainerFn.FITTING),
        current_epoch=1, global_step=6,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("stop", "name"), [(SIGTERMException(), "SIGTERM"), (KeyboardInterrupt(), "Ctrl-C (SIGINT)")]
)
def test_the_interrupt_report_names_last_ckpt(tmp_path: Path, stop, name) -> None:
    trainer = _fitting_trainer(tmp_path)
    with pytest.warns(UserWarning) as said:
        InterruptReport().on_exception(trainer, None, stop)
    assert str(said[0].message) == (
        f"{name} at epoch 1, step 6: that epoch's progress is lost; {tmp_path / 'last.ckpt'} "
        "holds the last finished epoch; resume with --ckpt_path last"
    )


def test_ctrl_c_during_fit_exits_130(monkeypatch, capsys) -> None:
    def lightning_fit(argv: list[str]) -> None:
        try:  # what Lightning's trainer does with a KeyboardInterrupt
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            sys.exit(1)

    monkeypatch.setattr(importlib.import_module("safecast.cli.main"), "dispatch", lightning_fit)
    with pytest.raises(SystemExit) as stop:
        main(["fit"])
    assert stop.value.code == 130
    assert "stopped by Ctrl-C (SIGINT)" in capsys.readouterr().out


CTRL_C_PROBE = """
import importlib, runpy
main = importlib.import_module("safecast.cli.main")
def interrupted(argv):  # a Ctrl-C that lands while a dataclass is built during an import
    exec("raise KeyboardInterrupt")
main.dispatch = interrupted
runpy.run_module("safecast.cli", run_name="__main__", alter_sys=True)
"""


@pytest.mark.slow
def test_ctrl_c_while_importing_exits_130_from_python_m(tmp_path: Path) -> None:
    """``python -m safecast.cli``: a Ctrl-C caught in ``exec``'d code made CPython exit by
    SIGINT (-2) after the Ctrl-C line."""
    (tmp_path / "ctrl_c_probe.py").write_text(CTRL_C_PROBE)
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    run = subprocess.run([sys.executable, "-m", "ctrl_c_probe", "fit"], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert run.returncode == 130, run.stderr[-2000:]
    assert run.stdout.strip() == "stopped by Ctrl-C (SIGINT)" and "Traceback" not in run.stderr


def test_ctrl_c_anywhere_in_main_exits_130(monkeypatch, capsys) -> None:
    def failing(argv: list[str]) -> None:
        raise ConfigError("a bad setting")

    def interrupted(text: str) -> None:
        raise KeyboardInterrupt  # Ctrl-C while the error line is printed

    main_module = importlib.import_module("safecast.cli.main")
    monkeypatch.setattr(main_module, "dispatch", failing)
    monkeypatch.setattr(main_module, "say_error", interrupted)
    with pytest.raises(SystemExit) as stop:
        main(["fit"])
    assert stop.value.code == 130
    assert "stopped by Ctrl-C (SIGINT)" in capsys.readouterr().out
