"""k-fold cross-validation by recording: folds partition the recordings, the table has its rows
and ± cells, and the mean-velocity reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from safecast.cli import main
from safecast.core.errors import ConfigError
from safecast.data.apolloscape import ApolloScapeDataModule
from safecast.data.folds import recording_folds
from safecast.models.baselines import mean_velocity
from tests.tiny_config import APOLLO, write_tiny_apollo_config

needs_apollo = pytest.mark.skipif(
    not APOLLO.is_dir(), reason=f"shared ApolloScape files not found at {APOLLO}"
)


def test_recording_folds_partition_the_names() -> None:
    names = [f"rec{i}" for i in range(11)]
    folds = recording_folds(names, 4, seed=3)
    assert sorted(folds) == sorted(names)
    sizes = np.bincount(list(folds.values()))
    assert sizes.size == 4 and sizes.max() - sizes.min() <= 1
    assert recording_folds(list(reversed(names)), 4, seed=3) == folds
    assert recording_folds(names, 4, seed=4) != folds
    with pytest.raises(ConfigError, match="needs at least 4 recordings"):
        recording_folds(names[:3], 4, seed=3)


@needs_apollo
def test_apolloscape_folds_test_every_file_once(tmp_path: Path) -> None:
    tested: list[set[str]] = []
    for fold in range(5):
        dm = ApolloScapeDataModule(
            paths=[str(APOLLO)], folds=5, fold=fold, cache_dir=str(tmp_path), batch_size=64
        )
        dm.setup("fit")
        pairs = list(zip(dm.sets, dm.split, strict=True))
        by_split = {
            code: {s.dense.name for s, lab in pairs if (lab == code).any()} for code in (0, 1, 2)
        }
        assert not by_split[2] & (by_split[0] | by_split[1])  # no test file is trained on
        assert len(by_split[1]) > 10  # validation drawn across the training files
        tested.append(by_split[2])
    assert set().union(*tested) == {p.stem for p in APOLLO.glob("*.txt")}
    assert sum(len(t) for t in tested) == len(set().union(*tested))  # each file tested once


@pytest.mark.slow
@needs_apollo
def test_kfold_table_on_a_tiny_two_fold_run(tmp_path: Path) -> None:
    config = write_tiny_apollo_config(tmp_path, tmp_path / "cache")
    root = tmp_path / "kfold"
    main(["kfold", "--config", str(config), "--folds", "2", "--methods", "safecast",
          "--root", str(root)])  # fmt: skip
    lines = (root / "kfold.md").read_text().splitlines()
    assert lines[0].startswith("| Model | WSADE | WSFDE | ADE vehicle | FDE vehicle |")
    labels = [line.split(" | ")[0] for line in lines[2:5]]
    assert labels == ["| SafeCast", "| CV (last two points)", "| CV (mean velocity)"]
    assert all(line.count(" ± ") == 8 and line.endswith("| 2 |") for line in lines[2:5])
    for fold in (0, 1):
        assert (root / "safecast" / "seed0" / f"fold{fold}" / "results.json").exists()


def test_mean_velocity_uses_the_observed_span() -> None:
    t_h, dt = 6, 0.5
    steps = torch.arange(t_h, dtype=torch.float32) - (t_h - 1)
    hist = torch.zeros(2, t_h, 1, 6)
    hist[:, :, 0, 1] = 2.0 * dt * steps  # 2 m/s along y ...
    hist[0, -2, 0, 1] += 0.3  # ... with a jitter on the second-last point of sample 0
    mask = torch.ones(2, t_h, 1, dtype=torch.bool)
    mask[1, :3] = False  # sample 1 observed for the last 3 steps only
    out = mean_velocity({"hist": hist, "hist_mask": mask}, t_f=2, dt=dt)
    torch.testing.assert_close(out[:, :, 1], torch.tensor([[1.0, 2.0], [1.0, 2.0]]))
