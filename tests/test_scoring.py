"""Every model is scored alike: the safety metrics use the RSS limits of the data (estimated
from its training split), whatever the network and its own RSS parameters."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import numpy as np
import pandas as pd
import pytest

from safecast.data import NGSIMDataModule
from safecast.data.accelerations import training_accelerations
from safecast.models.safecast import SafeCastConfig
from safecast.safety.params import estimate_rss_params
from safecast.training.module import SafeCastModule
from tests.ngsim_factory import vehicle, write_raw


def _speeding_and_braking(n_vehicles: int = 30, frames: int = 120) -> pd.DataFrame:
    """Three lanes; every other vehicle accelerates at 1 m/s², the rest brake at 1.8 m/s²."""
    parts = []
    t = np.arange(frames) / 10.0
    for k in range(n_vehicles):
        lane = 1 + k % 3
        accel = 1.0 if k % 2 else -1.8
        y = 10.0 * (k // 3) + 25.0 * t + 0.5 * accel * t**2
        parts.append(vehicle(k + 1, np.arange(1, frames + 1), y, lane))
    return pd.concat(parts, ignore_index=True)


@pytest.mark.parametrize(
    "network, options",
    [("cslstm", {}), ("safecast", {"estimate_rss": False})],
    ids=["cslstm", "safecast-fixed-rss"],
)
def test_safety_is_scored_with_the_datas_rss_limits(
    tmp_path: Path, network: str, options: dict
) -> None:
    write_raw(tmp_path / "rec.txt", _speeding_and_braking())
    dm = NGSIMDataModule(paths=[str(tmp_path / "rec.txt")], cache_dir=str(tmp_path / "c"))
    dm.setup("test")
    configured = SafeCastConfig().rss
    expected = estimate_rss_params(*training_accelerations(dm.sets, dm.split), base=configured)
    assert expected != configured  # the data's limits differ from the YAML's
    module = SafeCastModule(network=network, **options)
    trainer = L.Trainer(
        logger=False, enable_progress_bar=False, enable_model_summary=False,
        limit_test_batches=1, accelerator="cpu",
    )  # fmt: skip
    trainer.test(module, datamodule=dm, verbose=False)
    assert module.scoring_rss == expected
    assert module.rss is None or module.rss == configured  # the network keeps its own
