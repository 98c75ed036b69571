"""Sim-to-real pieces: fine-tuning from a checkpoint's weights (``model.init_checkpoint``) and
k-fold by vehicle for data with too few recordings (one real US-101 file)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from safecast.core.errors import ConfigError
from safecast.data import NGSIMDataModule
from safecast.data.folds import vehicle_folds
from safecast.evaluation.protocol import Evaluation
from safecast.models.safecast import SafeCastConfig
from safecast.safety.params import RSSParams
from safecast.training.module import SafeCastModule
from tests.module_factory import cslstm_module, safecast_module
from tests.tiny_config import US101


def _checkpoint(tmp_path: Path, module: SafeCastModule) -> Path:
    path = tmp_path / "init.ckpt"
    torch.save({"state_dict": module.state_dict()}, path)
    return path


def test_init_checkpoint_starts_fit_from_its_weights_and_rss(tmp_path: Path) -> None:
    torch.manual_seed(0)
    source = safecast_module()
    source.rss.set(RSSParams(a_max=3.1, b_max=4.2, b_min=2.2))
    path = _checkpoint(tmp_path, source)
    torch.manual_seed(1)
    module = safecast_module(init_checkpoint=str(path))
    assert not torch.equal(module.net.decoder.head.weight, source.net.decoder.head.weight)
    module.setup("fit")  # a fine-tuning keeps its start's RSS limits: nothing is estimated
    for name, value in source.net.state_dict().items():
        assert torch.equal(module.net.state_dict()[name], value), name
    assert module.rss.params == source.rss.params and module.net.rss is module.rss


def test_a_cslstm_fine_tuning_keeps_its_starts_rss_limits(tmp_path: Path) -> None:
    """CS-LSTM reads no RSS limits, but its run has them (the safety metrics score with them)."""
    source = cslstm_module()
    source.rss.set(RSSParams(a_max=2.4, b_max=5.0, b_min=2.0))
    module = cslstm_module(init_checkpoint=str(_checkpoint(tmp_path, source)))
    module.setup("fit")
    assert module.rss.params == source.rss.params


def test_checkpoint_of_the_earlier_layout_brings_its_rss_parameters(tmp_path: Path) -> None:
    """Before the ``net.rss`` buffer, checkpoints kept the RSS parameters beside the state."""
    source = safecast_module()
    source.rss.set(RSSParams(a_max=2.7, b_max=6.1, b_min=1.9))
    state = {k: v for k, v in source.state_dict().items() if not k.endswith("rss.values")}
    path = tmp_path / "legacy.ckpt"
    torch.save({"state_dict": state, "rss_params": source.rss.params.to_dict()}, path)
    module = safecast_module(init_checkpoint=str(path))
    module.setup("fit")
    assert module.rss.params == source.rss.params


def test_init_checkpoint_of_another_network_is_a_clear_error(tmp_path: Path) -> None:
    path = _checkpoint(tmp_path, safecast_module(SafeCastConfig(variant="small")))
    with pytest.raises(ConfigError, match="different network"):
        safecast_module(init_checkpoint=str(path)).setup("fit")
    with pytest.raises(ConfigError, match="no such checkpoint file"):
        safecast_module(init_checkpoint=str(tmp_path / "missing.ckpt")).setup("fit")
    apollo = safecast_module(SafeCastConfig(t_f=6, dt=0.5), evaluation=Evaluation((1.0, 3.0)))
    path = tmp_path / "apollo.ckpt"
    torch.save({"state_dict": apollo.state_dict(), "hyper_parameters": dict(apollo.hparams)}, path)
    with pytest.raises(ConfigError, match=r"forecasts 6 steps of 0.5 s, the data 25 steps of 0.2"):
        safecast_module(init_checkpoint=str(path)).setup("fit")


def test_vehicle_folds_deal_every_vehicle_into_one_fold() -> None:
    rows = np.repeat(np.arange(100, 123), 4)
    folds = vehicle_folds(rows, "rec", 5, seed=0)
    per_vehicle = {v: set(folds[rows == v]) for v in np.unique(rows)}
    assert all(len(f) == 1 for f in per_vehicle.values())
    sizes = np.bincount([f.pop() for f in per_vehicle.values()], minlength=5)
    assert sizes.max() - sizes.min() <= 1
    assert np.array_equal(vehicle_folds(rows[::-1], "rec", 5, seed=0), folds[::-1])
    with pytest.raises(ConfigError, match="at least 5 vehicles"):
        vehicle_folds(np.arange(3), "rec", 5, seed=0)


@pytest.mark.skipif(not US101.is_dir(), reason=f"shared US-101 recordings not found at {US101}")
def test_us101_vehicle_folds_test_every_target_once(tmp_path: Path) -> None:
    tested: list[set[int]] = []
    for fold in range(3):
        dm = NGSIMDataModule(
            paths=[str(US101)], folds=3, fold=fold, fold_by="vehicle", cache_dir=str(tmp_path)
        )
        dm.setup("fit")
        (sset,), (labels,) = dm.sets, dm.split
        targets = sset.dense.vehicle_id[sset.target]
        by_split = {code: set(targets[labels == code].tolist()) for code in (0, 1, 2)}
        assert by_split[0] and by_split[1] and by_split[2]
        assert not by_split[2] & (by_split[0] | by_split[1])
        tested.append(by_split[2])
    assert sum(len(t) for t in tested) == len(set().union(*tested))
    assert set().union(*tested) == set(targets.tolist())
