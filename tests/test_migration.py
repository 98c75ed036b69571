"""Checkpoints of safecast 0.3/0.4 (``safecast.training.migration``): 0.4's SUMO checkpoint (kept
as ``tests/data/safecast-sumo-0.4.ckpt`` when 0.6 shipped a new one) and the shipped ApolloScape
ensemble, written by 0.4, load in today's layout and forecast as the network their weights
make; an 0.4 CS-LSTM checkpoint keeps its time base; resuming an 0.4 fit is refused in one line
naming what moved. (``tests/test_shipped_checkpoints.py`` scores the shipped ones to their
cards.)"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import pytest
import torch

from safecast.cli import main
from safecast.models.cslstm import CSLSTM, CSLSTMConfig
from safecast.models.safecast import SafeCast, SafeCastConfig
from safecast.safety.params import RSSParams
from safecast.training.loading import load_module
from safecast.training.migration import MOVED, legacy_options, migrate, moved_to
from tests.batch_factory import make_batch
from tests.tiny_config import REPO

SUMO = REPO / "tests" / "data" / "safecast-sumo-0.4.ckpt"
SHIPPED_SUMO = REPO / "checkpoints" / "sumo" / "safecast-sumo.ckpt"
APOLLO = REPO / "checkpoints" / "apolloscape" / "safecast-apolloscape.ckpt"


def _raw(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=False)


def test_the_04_checkpoints_are_of_the_04_layout_and_the_new_sumo_one_is_not() -> None:
    for path in (SUMO, APOLLO):
        hparams = _raw(path)["hyper_parameters"]
        assert legacy_options(hparams) == [f"model.{k}" for k in MOVED if k in hparams]
        assert "model.network" in legacy_options(hparams) and "net" not in hparams
    hparams = _raw(SHIPPED_SUMO)["hyper_parameters"]
    assert legacy_options(hparams) == [] and "net" in hparams


def test_an_04_checkpoint_loads_as_the_network_its_weights_make() -> None:
    old = _raw(SUMO)
    config = {k: v for k, v in old["hyper_parameters"]["model"].items() if k != "rss"}
    net = SafeCast(SafeCastConfig(**config))
    state = {k[4:]: v for k, v in old["state_dict"].items() if k.startswith("net.")}
    state["rss.values"] = state.pop("rss")  # 0.4's buffer: the network's RSS limits
    net.load_state_dict(state)
    module = load_module(str(SUMO))
    assert module.net.config == net.config and module.net.config.dt == 0.2
    assert module.rss.params == net.rss.params and module.net.rss is module.rss
    adam = {"class_path": "torch.optim.Adam", "init_args": {"lr": 0.001}}
    assert module.hparams.optimizer == adam and module.hparams.scheduler["init_args"] == {"T_0": 5}
    batch = make_batch(b=4)
    with torch.no_grad():
        torch.testing.assert_close(module.net.eval()(batch).traj, net.eval()(batch).traj)


def test_an_04_ensemble_keeps_each_members_rss_limits() -> None:
    old = _raw(APOLLO)
    module = load_module(str(APOLLO))
    assert len(module.members) == 1 and module.net.config.dt == 0.5
    member = RSSParams.from_tuple(old["state_dict"]["members.0.rss"].tolist())
    assert module.members[0].rss.params == member and module.members[0].rss is not module.rss


def test_an_04_cslstm_checkpoint_keeps_its_time_base_and_configured_rss() -> None:
    cslstm = CSLSTM(CSLSTMConfig(t_f=6, dt=0.5))
    urban = RSSParams.urban().to_dict()
    model = {**asdict(SafeCastConfig(t_f=6)), "rss": urban}
    hparams = {"model": model, "network": "cslstm", "cslstm": None, "lr": 0.002, "rate_hz": 2.0,
               "restart_epochs": 0, "pretrain_epochs": 2}  # fmt: skip
    state = {f"net.{k}": v for k, v in cslstm.state_dict().items()}
    new = migrate({"hyper_parameters": hparams, "state_dict": state})
    net = new["hyper_parameters"]["net"]
    assert net["class_path"] == "safecast.models.cslstm.CSLSTM"
    assert (net["init_args"]["config"]["t_f"], net["init_args"]["config"]["dt"]) == (6, 0.5)
    assert new["hyper_parameters"]["optimizer"]["init_args"] == {"lr": 0.002}
    assert new["hyper_parameters"]["scheduler"]["init_args"] == {"T_0": 1}  # as 0.4 clamped it
    assert (
        new["hyper_parameters"]["rss"] == urban and new["hyper_parameters"]["pretrain_epochs"] == 2
    )
    assert RSSParams.from_tuple(new["state_dict"]["rss.values"].tolist()) == RSSParams.urban()
    assert migrate(new) == new  # today's layout is left as it is


@pytest.mark.parametrize(
    ("option", "now"),
    [
        ("model.model.hidden", "model.net.init_args.config.hidden"),
        ("model.model.rss.mu", "model.rss.mu"),
        ("model.lr", "model.optimizer.init_args.lr"),
        ("model.restart_epochs", "model.scheduler.init_args.T_0"),
        ("model.pretrain_epochs", None),
    ],
)
def test_moved_options_are_named_where_they_are_now(option: str, now: str | None) -> None:
    assert moved_to(option) == now


def test_resuming_an_04_fit_is_refused_naming_what_moved(tmp_path: Path, capsys) -> None:
    argv = ["fit", "--config", "experiments/sumo.yaml", "--ckpt_path", str(SUMO),
            "--trainer.default_root_dir", str(tmp_path), "--trainer.logger", "false"]  # fmt: skip
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    text = " ".join(capsys.readouterr().out.split())
    assert text.startswith(f"error: --ckpt_path {SUMO} was written by safecast 0.4 or earlier")
    assert "model.model, model.network, model.cslstm, model.lr, model.restart_epochs" in text
    assert "its fit cannot resume" in text
