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
    "module", ["safecast.models.safecast", "safecast.training.losses", "safecast.models.registry"]
)
def test_network_side_loads_nothing_heavy(module: str) -> None:
    assert _loaded(f"import {module}") == []


def test_datamodules_do_not_load_the_simulator() -> None:
    loaded = _loaded("from safecast.data import NGSIMDataModule, SUMODataModule")
    assert "safecast.sim" not in loaded and "libsumo" not in loaded
