"""Faithful resume: a fit SIGKILLed mid-epoch and resumed from last.ckpt ends bit-identical to
the uninterrupted run; last.ckpt is the latest epoch even when validation did not improve."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from safecast.data.sampling import EpochShuffleSampler
from tests.tiny_config import REPO, write_tiny_config

pytestmark = pytest.mark.slow

EPOCHS = 3
BATCHES_PER_EPOCH = 4  # 128 training samples, batch 32


def _terminal_sigint() -> None:
    """In the child, SIGINT as a terminal's shell leaves it (a pytest worker may ignore it, and
    an ignored SIGINT is inherited: Python then never raises KeyboardInterrupt)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _fit(config: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO), "WANDB_MODE": "offline"}
    command = [sys.executable, "-m", "safecast.cli", "fit", "--config", str(config), *extra]
    return subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=600, preexec_fn=_terminal_sigint)  # fmt: skip


def _last(config: Path) -> dict:
    path = config.parent / "out" / "checkpoints" / "last.ckpt"
    return torch.load(path, map_location="cpu", weights_only=False)


def _assert_identical(a: dict, b: dict) -> None:
    assert a["epoch"] == b["epoch"] and a["global_step"] == b["global_step"]
    assert a["state_dict"].keys() == b["state_dict"].keys()
    for key, value in a["state_dict"].items():
        assert torch.equal(value, b["state_dict"][key]), key
    for x, y in zip(
        a["optimizer_states"][0]["state"].values(),
        b["optimizer_states"][0]["state"].values(),
        strict=True,
    ):
        assert all(torch.equal(x[k], y[k]) for k in x)
    assert a["lr_schedulers"] == b["lr_schedulers"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory, sumo_cache: Path) -> dict[str, Path]:
    configs = {
        name: write_tiny_config(tmp_path_factory.mktemp(name), sumo_cache, max_epochs=EPOCHS)
        for name in ("straight", "killed")
    }
    done = _fit(configs["straight"])
    assert done.returncode == 0, done.stderr[-3000:]
    mid_epoch = BATCHES_PER_EPOCH + BATCHES_PER_EPOCH // 2
    killed = _fit(
        configs["killed"],
        "--trainer.callbacks+=tests.callbacks.KillAtStep",
        f"--trainer.callbacks.step={mid_epoch}",
    )
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-3000:]
    return configs


def test_killed_and_resumed_fit_is_bit_identical(runs: dict[str, Path]) -> None:
    interrupted = _last(runs["killed"])
    assert interrupted["epoch"] == 0  # killed in the middle of epoch 1
    resumed = _fit(runs["killed"], "--ckpt_path", "last")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    _assert_identical(_last(runs["straight"]), _last(runs["killed"]))


def test_test_metrics_of_resumed_run_equal_uninterrupted(runs: dict[str, Path]) -> None:
    from safecast.training.cli import lightning_cli

    scores = []
    for name in ("straight", "killed"):
        config = runs[name]
        ckpt = config.parent / "out" / "checkpoints" / "last.ckpt"
        cli = lightning_cli(["--config", str(config), "--trainer.logger", "false"], run=False)
        scores.append(cli.trainer.test(cli.model, datamodule=cli.datamodule, ckpt_path=ckpt)[0])
    assert scores[0] == scores[1]
    assert scores[0]["test/rmse_avg"] > 0


def test_last_checkpoint_is_the_latest_epoch_every_epoch(runs: dict[str, Path]) -> None:
    """The best checkpoint may be older than the last epoch; last.ckpt never is."""
    last = _last(runs["straight"])
    assert last["epoch"] == EPOCHS - 1
    assert last["global_step"] == EPOCHS * BATCHES_PER_EPOCH


def test_last_checkpoint_written_after_a_non_improving_epoch(
    tmp_path: Path, sumo_cache: Path
) -> None:
    """Validation gets worse after epoch 0: best stays at epoch 0, last.ckpt moves on."""
    config = write_tiny_config(tmp_path, sumo_cache, max_epochs=3)
    done = _fit(config, "--trainer.callbacks+=tests.callbacks.WorseningMonitor")
    assert done.returncode == 0, done.stderr[-3000:]
    assert _last(config)["epoch"] == 2
    best = list((tmp_path / "out" / "checkpoints").glob("best-*.ckpt"))
    assert [p.name for p in best] == ["best-epoch=00.ckpt"]


def test_monitor_epoch_max_selects_the_last_epoch(tmp_path: Path, sumo_cache: Path) -> None:
    """``monitor: epoch`` + ``monitor_mode: max`` (experiments/sim2real.yaml): the best
    checkpoint is the last epoch's even when validation gets worse."""
    config = write_tiny_config(tmp_path, sumo_cache, max_epochs=3)
    cfg = yaml.safe_load(config.read_text())
    cfg["trainer"]["callbacks"][0]["init_args"].update(monitor="epoch", mode="max")
    config.write_text(yaml.safe_dump(cfg))
    done = _fit(config, "--trainer.callbacks+=tests.callbacks.WorseningMonitor")
    assert done.returncode == 0, done.stderr[-3000:]
    best = list((tmp_path / "out" / "checkpoints").glob("best-*.ckpt"))
    assert [p.name for p in best] == ["best-epoch=02.ckpt"]


def test_epoch_sampler_order_depends_on_seed_and_epoch_only() -> None:
    sampler = EpochShuffleSampler(50, seed=7)
    sampler.set_epoch(3)
    third = list(sampler)
    fresh = EpochShuffleSampler(50, seed=7)
    fresh.set_epoch(3)
    assert list(fresh) == third and sorted(third) == list(range(50))
    fresh.set_epoch(4)
    assert list(fresh) != third
    assert list(EpochShuffleSampler(50, seed=8)) != list(EpochShuffleSampler(50, seed=7))
    assert list(EpochShuffleSampler(50, seed=(7, 1))) != list(EpochShuffleSampler(50, seed=7))


def test_agent_count_batches_partition_each_epoch_and_depend_on_seed_and_epoch_only() -> None:
    from safecast.data.sampling import AgentCountBatchSampler

    counts = np.random.default_rng(0).integers(1, 40, 1000)

    def epoch(e: int, seed: int = 7) -> list[list[int]]:
        order = EpochShuffleSampler(1000, seed=seed)
        order.set_epoch(e)
        return list(AgentCountBatchSampler(order, 32, False, counts, (seed,), pool=8))

    first = epoch(0)
    assert sorted(i for b in first for i in b) == list(range(1000))
    assert [len(b) for b in first].count(32) == len(first) - 1 == 1000 // 32
    assert epoch(0) == first and epoch(1) != first and epoch(0, seed=8) != first
    padded = sum(len(b) * counts[b].max() for b in first)
    shuffled = np.asarray(list(EpochShuffleSampler(1000, seed=7)))
    plain = [shuffled[k : k + 32] for k in range(0, 1000, 32)]
    assert padded < 0.75 * sum(len(b) * counts[b].max() for b in plain)
    spread = [counts[b].max() - counts[b].min() for b in first[:-1]]
    assert np.median(spread) <= 6
    heavy = [counts[b].mean() for b in first[:8]]
    assert heavy != sorted(heavy), "the batches of a pool are visited in random order"


def test_sigterm_exits_143_saying_what_was_lost(tmp_path: Path, sumo_cache: Path) -> None:
    """A scheduler's SIGTERM mid-epoch: the run stops with status 143 (never 0), says that the
    epoch in progress is lost and where it resumes, and ``--ckpt_path last`` finishes it."""
    config = write_tiny_config(tmp_path, sumo_cache, max_epochs=2)
    mid_epoch = BATCHES_PER_EPOCH + BATCHES_PER_EPOCH // 2
    stopped = _fit(config, "--trainer.callbacks+=tests.callbacks.SignalAtStep",
                   f"--trainer.callbacks.step={mid_epoch}")  # fmt: skip
    assert stopped.returncode == 143, stopped.stderr[-3000:]
    said = " ".join((stopped.stdout + stopped.stderr).split())
    assert "SIGTERM at epoch 1" in said and "progress is lost" in said
    assert "last.ckpt holds the last finished epoch" in said
    assert "resume with --ckpt_path last" in said and "stopped by SIGTERM" in said
    assert _last(config)["epoch"] == 0
    resumed = _fit(config, "--ckpt_path", "last")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert _last(config)["epoch"] == 1


def test_ctrl_c_exits_130_naming_where_the_fit_resumes(tmp_path: Path, sumo_cache: Path) -> None:
    """Ctrl-C mid-epoch: status 130 (not the 1 of a failed command, which Lightning exits
    with), and the line saying which checkpoint ``--ckpt_path last`` resumes."""
    config = write_tiny_config(tmp_path, sumo_cache, max_epochs=2)
    mid_epoch = BATCHES_PER_EPOCH + BATCHES_PER_EPOCH // 2
    stopped = _fit(config, "--trainer.callbacks+=tests.callbacks.SignalAtStep",
                   f"--trainer.callbacks.step={mid_epoch}",
                   f"--trainer.callbacks.signal={int(signal.SIGINT)}")  # fmt: skip
    assert stopped.returncode == 130, stopped.stderr[-3000:]
    said = " ".join((stopped.stdout + stopped.stderr).split())
    assert "Ctrl-C (SIGINT) at epoch 1" in said and "stopped by Ctrl-C (SIGINT)" in said
    assert "last.ckpt holds the last finished epoch; resume with --ckpt_path last" in said
    assert _last(config)["epoch"] == 0
