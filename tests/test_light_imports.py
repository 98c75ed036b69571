"""Light imports: the network and its losses/metrics load no simulator, Lightning or pandas;
the DataModules load the simulator only when a SUMO dataset is simulated (each checked in a
fresh interpreter)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.tiny_config import REPO

pytestmark = pytest.mark.slow

HEAVY = ("lightning", "pandas", "h5py", "libsumo", "sumolib", "safecast.sim")


def _loaded(statement: str) -> list[str]:
    code = f"import sys; {statement}; print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    run = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True
    )
    return run.stdout.split()


@pytest.mark.parametrize(
    "module", ["safecast.models.safecast", "safecast.training.losses", "safecast.models.cslstm"]
)
def test_network_side_loads_nothing_heavy(module: str) -> None:
    assert _loaded(f"import {module}") == []


def test_datamodules_do_not_load_the_simulator() -> None:
    loaded = _loaded("from safecast.data import NGSIMDataModule, SUMODataModule")
    assert "safecast.sim" not in loaded and "libsumo" not in loaded


COMMAND_LINES = [["--version"], ["--help"], *([c, "--help"] for c in (
    "fit", "validate", "test", "predict", "run", "ablation", "compare", "kfold", "simulate",
    "data-stats", "params", "plot-sample", "evaluate-apolloscape", "export", "figures",
    "tables", "guf-gradient", "ensemble",
))]  # fmt: skip


@pytest.mark.parametrize("argv", COMMAND_LINES, ids=" ".join)
def test_version_and_help_load_neither_torch_nor_lightning(argv: list[str]) -> None:
    statement = (
        "from safecast.cli import main\n"
        f"try:\n    main({argv!r})\nexcept SystemExit as stop:\n    assert stop.code in (0, None)"
    )
    loaded = "print('LOADED', 'torch' in sys.modules, 'lightning' in sys.modules)"
    code = f"import sys\n{statement}\n{loaded}"
    run = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.splitlines()[-1] == "LOADED False False"
