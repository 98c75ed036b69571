"""``SafeCastModule`` is given its parts (``model.net``, ``model.optimizer``,
``model.scheduler``): any network with a time-base config, any optimizer and schedule; its
hyper-parameters record them as the command line gives them, so its checkpoint rebuilds it."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import pytest
import torch

from safecast.core.errors import ConfigError
from safecast.models.safecast import SafeCastConfig
from safecast.training.loading import load_module
from safecast.training.module import SafeCastModule
from tests.batch_factory import make_batch
from tests.module_factory import cslstm_module, safecast_module


def test_the_optimizer_and_the_schedule_are_the_given_ones() -> None:
    module = safecast_module(
        optimizer=partial(torch.optim.SGD, lr=0.1, momentum=0.9),
        scheduler=partial(torch.optim.lr_scheduler.StepLR, step_size=2),
    )
    configured = module.configure_optimizers()
    optimizer, schedule = configured["optimizer"], configured["lr_scheduler"]
    assert isinstance(optimizer, torch.optim.SGD) and optimizer.defaults["momentum"] == 0.9
    assert optimizer.defaults["fused"] is True  # left unset: fused where it can be
    assert isinstance(schedule["scheduler"], torch.optim.lr_scheduler.StepLR)
    assert schedule["interval"] == "epoch"
    assert "lr_scheduler" not in safecast_module().configure_optimizers()  # None: constant
    refused = safecast_module(optimizer=partial(torch.optim.Adam, lr=-1.0))
    with pytest.raises(ConfigError, match=r"model\.optimizer: Invalid learning rate: -1\.0"):
        refused.configure_optimizers()


def test_a_module_built_in_python_reloads_from_its_checkpoint(tmp_path: Path) -> None:
    torch.manual_seed(0)
    for module in (safecast_module(SafeCastConfig(hidden=32)), cslstm_module()):
        assert module.hparams.optimizer == {"class_path": "torch.optim.adam.Adam"}
        path = tmp_path / "m.ckpt"
        torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams)},
                   path)  # fmt: skip
        loaded = load_module(str(path))
        assert type(loaded.net) is type(module.net) and loaded.net.config == module.net.config
        batch = make_batch(b=3)
        with torch.no_grad():
            torch.testing.assert_close(loaded(batch).traj, module.eval()(batch).traj)


def test_a_network_without_a_config_of_its_time_base_is_named() -> None:
    with pytest.raises(ConfigError, match=r"model\.net: Linear has no config dataclass with t_f"):
        SafeCastModule(torch.nn.Linear(2, 2))
