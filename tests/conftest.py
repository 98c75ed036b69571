"""Shared fixtures and the two test tiers.

``make test`` runs everything not marked ``slow`` (the marker is registered in pyproject:
tests that train beyond a few steps, start a subprocess, simulate SUMO, export ONNX or open a
browser); ``make test-all`` runs both tiers with the thorough Hypothesis profile.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hypothesis import settings

settings.register_profile("fast", max_examples=25)
settings.register_profile("thorough", max_examples=100)
settings.load_profile("fast")


@pytest.fixture
def one_thread():
    """Tiny tensors gain nothing from intra-op threads, and lose a lot on a busy machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def sumo_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One cache folder for every tiny SUMO config of a pytest run: the 60 s recording is
    simulated once and read from the cache by every later test (cache entries are keyed by
    their settings, so tests with other settings still get their own)."""
    return tmp_path_factory.mktemp("sumo-cache")


def _untracked(repo: Path) -> set[str] | None:
    """Files in the checkout that git neither tracks nor ignores (None outside a git checkout)."""
    import subprocess

    done = subprocess.run(
        ["git", "-C", str(repo), "ls-files", "--others", "--exclude-standard"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    return set(done.stdout.split()) if done.returncode == 0 else None


@pytest.fixture(scope="session", autouse=True)
def leaves_the_checkout_clean():
    """No test writes into the repository (a run with no output folder once left its
    config.yaml at the root): files that appear untracked during the session fail it."""
    repo = Path(__file__).resolve().parents[1]
    before = _untracked(repo)
    yield
    after = _untracked(repo)
    if before is not None and after is not None:
        assert after <= before, f"tests wrote into the checkout: {sorted(after - before)}"
