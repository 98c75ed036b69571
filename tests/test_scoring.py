"""The RSS limits once: ``fit`` estimates the run's limits from the training split, whatever
the network (CS-LSTM reads none, its run has them), and the network's RSS features and the
safety metrics read that one object; ``model.estimate_rss: false`` keeps ``model.rss``."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import numpy as np
import pandas as pd
import pytest

from safecast.core.forecast import Forecast
from safecast.data import NGSIMDataModule
from safecast.data.accelerations import training_accelerations
from safecast.safety.params import RSSParams, estimate_rss_params
from tests.module_factory import cslstm_module, safecast_module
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
    "build, options, estimated",
    [(cslstm_module, {}, True), (safecast_module, {}, True),
     (safecast_module, {"estimate_rss": False}, False)],
    ids=["cslstm", "safecast", "safecast-fixed-rss"],
)  # fmt: skip
def test_the_network_and_the_metrics_read_the_runs_rss_limits(
    tmp_path: Path, build, options: dict, estimated: bool
) -> None:
    write_raw(tmp_path / "rec.txt", _speeding_and_braking())
    dm = NGSIMDataModule(paths=[str(tmp_path / "rec.txt")], cache_dir=str(tmp_path / "c"))
    dm.setup("fit")
    configured = RSSParams.highway()
    data = estimate_rss_params(*training_accelerations(dm.sets, dm.split), base=configured)
    assert data != configured  # the data's limits differ from the YAML's
    module = build(**options)
    scored = []
    update = module.scores["val"].update

    def recorded(out: Forecast, batch: dict, rss: RSSParams) -> None:
        scored.append(rss)
        update(out, batch, rss)

    module.scores["val"].update = recorded
    trainer = L.Trainer(
        logger=False, enable_progress_bar=False, enable_model_summary=False, max_epochs=1,
        limit_train_batches=1, limit_val_batches=1, num_sanity_val_steps=0,
        enable_checkpointing=False, accelerator="cpu",
    )  # fmt: skip
    trainer.fit(module, datamodule=dm)
    assert module.rss.params == (data if estimated else configured)
    assert scored and all(rss is module.rss.params for rss in scored)
    assert getattr(module.net, "rss", module.rss) is module.rss  # SafeCast's features read it


def test_the_safety_table_says_whose_limits_score_each_row() -> None:
    from safecast.reporting.matrix_tables import seed_safety_markdown
    from safecast.reporting.records import Cell

    scores = {"rss_violation": 0.1, "collision": 0.0}
    estimated, configured = {"a_max": 1.5}, RSSParams.highway().to_dict()

    def cell(method: str, limits: dict, fold: int | None = None) -> tuple[Cell, dict]:
        record = {"model": scores, "constant_velocity": scores, "scoring_rss": limits}
        return Cell(method, 0, fold, None if fold is None else 2), {**record, "fold": fold}

    alike = seed_safety_markdown([cell("G", estimated), cell("D", estimated)])
    assert "Every row is scored with the same RSS limits, the data's: a_max 1.5." in alike
    folds = [cell("G", estimated, 0), cell("D", configured, 1)]
    assert "that fold's RSS limits" in seed_safety_markdown(folds)
    fixed = seed_safety_markdown([cell("G", estimated), cell("fixed_rss", configured)])
    assert "scored with their runs' RSS limits, which differ" in fixed
    assert "| Method G | 10.000 |" in fixed
