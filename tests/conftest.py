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
