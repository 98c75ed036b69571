"""The checkpoints shipped in ``checkpoints/`` load on a fresh clone and reproduce their model
cards: each ``checkpoints/<name>/card.json`` names the checkpoint, the ``safecast test`` command
that scores it on the shared data and the scores it gave; the test runs that command and
compares every score, and checks that the card's page (``README.md`` beside it) prints them."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from safecast.cli import main
from tests.tiny_config import REPO

CARDS = sorted((REPO / "checkpoints").glob("*/card.json"))
SHARED = REPO.parent / "shared" / "data"


def on_shared_data(test):
    """A slow test of a card's command on the shared data, run from the repository root."""
    skip = pytest.mark.skipif(not SHARED.is_dir(), reason=f"the shared data is not at {SHARED}")
    return pytest.mark.slow(skip(pytest.mark.usefixtures("in_repo")(test)))


@pytest.fixture
def in_repo(monkeypatch: pytest.MonkeyPatch) -> None:
    """The cards' commands name paths relative to the repository root."""
    monkeypatch.chdir(REPO)


def _card(path: Path) -> dict:
    return json.loads(path.read_text())


@pytest.mark.parametrize("card", CARDS, ids=[p.parent.name for p in CARDS])
def test_the_checkpoint_is_weights_only_and_small(card: Path) -> None:
    checkpoint = REPO / _card(card)["checkpoint"]
    assert checkpoint.stat().st_size <= 5 * 2**20
    loaded = torch.load(checkpoint, map_location="cpu", weights_only=False)
    assert "optimizer_states" not in loaded and loaded["safecast_weights_only"] is True
    page = (card.parent / "README.md").read_text()
    for value in _card(card)["scores"].values():
        assert f"{value:.4f}" in page  # the card prints every score it holds


@on_shared_data
@pytest.mark.parametrize("card", CARDS, ids=[p.parent.name for p in CARDS])
def test_the_checkpoint_reproduces_its_card(card: Path, tmp_path: Path) -> None:
    spec = _card(card)
    logger = ["--trainer.logger", "lightning.pytorch.loggers.CSVLogger",
              "--trainer.logger.save_dir", str(tmp_path),
              "--data.init_args.cache_dir", str(tmp_path / "cache")]  # fmt: skip
    main([*spec["reproduce"], *logger])
    rows = list(csv.DictReader(next(tmp_path.rglob("metrics.csv")).open()))
    logged = {k: float(v) for row in rows for k, v in row.items() if v}
    for key, value in spec["scores"].items():
        assert logged[key] == pytest.approx(value, rel=1e-4, abs=1e-5), key


TESTED = [card for card in CARDS if _card(card)["reproduce"][0] == "test"]
"""The cards scored by ``safecast test``: their data has a test split to forecast and draw."""


@on_shared_data
@pytest.mark.parametrize("card", TESTED, ids=[p.parent.name for p in TESTED])
def test_the_checkpoint_forecasts_and_draws_its_cards_data(card: Path, tmp_path: Path) -> None:
    options = _card(card)["reproduce"][1:]
    cache = ["--data.init_args.cache_dir", str(tmp_path / "cache")]
    main(["predict", *options, *cache, "--trainer.logger", "false",
          "--trainer.callbacks+=safecast.training.prediction.PredictionWriter",
          f"--trainer.callbacks.output_dir={tmp_path / 'forecasts'}"])  # fmt: skip
    assert len(np.load(tmp_path / "forecasts" / "predictions.npz")["traj_dataset"]) > 0
    main(["figures", *options, *cache, "--scenes", "1", "--out", str(tmp_path / "figures")])
    assert (tmp_path / "figures" / "multimodal_0.png").stat().st_size > 5000
