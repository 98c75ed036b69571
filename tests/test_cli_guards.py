"""The CLI refuses what it should (issue: "Nothing lost, nothing silent", CLI and training
guards): missing checkpoints, contradicting options, out-of-range settings, non-finite losses —
each as one clear line, with the traceback behind --debug."""

from __future__ import annotations

import csv
import importlib
import json
import logging
import os
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import lightning
import pytest
import torch
import yaml
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.trainer.states import TrainerFn
from lightning.pytorch.utilities.exceptions import SIGTERMException

from safecast.cli import main
from safecast.core.errors import ConfigError
from safecast.training import losses
from safecast.training.callbacks import InterruptReport
from safecast.training.cli import lightning_cli
from tests.module_factory import safecast_module
from tests.tiny_config import REPO, write_tiny_config


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory, sumo_cache: Path) -> Path:
    """A tiny config with one fitted epoch (last.ckpt exists)."""
    root = tmp_path_factory.mktemp("guards")
    config = write_tiny_config(root, sumo_cache)
    main(["fit", "--config", str(config)])
    return config


def test_fit_writes_run_json(trained: Path) -> None:
    record = json.loads((trained.parent / "out" / "run.json").read_text())
    assert record["command"].startswith("safecast fit --config")
    assert (
        record["last checkpoint"].endswith("last.ckpt")
        and "best-epoch" in record["best checkpoint"]
    )
    assert record["options"]["data.init_args.seed"] == 42 and record["code"]["version"]


def _fails(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    captured = capsys.readouterr()
    return " ".join((captured.out + captured.err).split())


def test_test_and_predict_need_a_checkpoint(trained: Path, capsys) -> None:
    for command in ("test", "predict", "validate"):
        text = _fails([command, "--config", str(trained)], capsys)
        assert "needs --ckpt_path" in text and "Traceback" not in text


def test_evaluating_best_or_hpc_is_refused(trained: Path, tmp_path: Path, capsys) -> None:
    (tmp_path / "hpc_ckpt_1.ckpt").write_bytes(b"")  # an hpc file skipped the seen-data guard
    for command in ("test", "validate", "predict"):
        for name in ("best", "hpc"):
            argv = [command, "--config", str(trained), "--ckpt_path", name,
                    "--trainer.default_root_dir", str(tmp_path)]  # fmt: skip
            [line] = _said(argv, capsys)
            assert line == (
                f"error: --ckpt_path {name}: `safecast {command}` takes the checkpoint file to "
                "score (a run's best.ckpt, say) or 'last'"
            )


@pytest.mark.parametrize("command", ["fit", "validate", "data-stats"])
def test_a_root_or_cache_folder_at_or_under_a_file_is_named(
    command: str, trained: Path, tmp_path: Path, capsys
) -> None:
    file = tmp_path / "notes.txt"
    file.write_text("a file")
    given = {"fit": ["--config", str(trained)], "data-stats": [],  # data-stats: the SUMO default
             "validate": ["--config", str(trained), "--untrained", "true"]}  # fmt: skip
    for option in ("trainer.default_root_dir", "data.init_args.cache_dir"):
        for path in (file, file / "sub"):
            argv = [command, *given[command], f"--{option}", str(path)]
            lines = _said(argv, capsys)
            assert lines[-1] == f"error: {option} {path}: {file} is a file, not a folder", lines


def test_untrained_weights_only_on_request(trained: Path) -> None:
    argv = [
        "validate",
        "--config",
        str(trained),
        "--untrained",
        "true",
        "--trainer.logger",
        "false",
    ]
    cli = lightning_cli(argv)
    assert torch.isfinite(cli.trainer.callback_metrics["val/rmse_avg"])
    fitted = torch.load(trained.parent / "out" / "checkpoints" / "last.ckpt", weights_only=False)
    own = cli.model.state_dict()
    assert any(
        not torch.equal(own[k], v) for k, v in fitted["state_dict"].items() if v.is_floating_point()
    )


def test_ckpt_path_last_without_checkpoint_is_an_error(
    tmp_path: Path, sumo_cache: Path, capsys
) -> None:
    config = write_tiny_config(tmp_path, sumo_cache)
    text = _fails(["test", "--config", str(config), "--ckpt_path", "last"], capsys)
    assert "no last*.ckpt in" in text and str(tmp_path / "out" / "checkpoints") in text


def test_missing_checkpoint_file_is_an_error(trained: Path, tmp_path: Path, capsys) -> None:
    missing = tmp_path / "nope.ckpt"
    text = _fails(["test", "--config", str(trained), "--ckpt_path", str(missing)], capsys)
    assert f"--ckpt_path {missing}: no such checkpoint file" in text


@pytest.mark.parametrize(
    "option", ["--model.net.init_args.config.ablation", "--model.net.config.ablation"]
)
def test_model_option_contradicting_the_checkpoint_is_an_error(
    trained: Path, option: str, capsys
) -> None:
    argv = ["test", "--config", str(trained), "--ckpt_path", "last", option, "D"]
    text = _fails(argv, capsys)
    assert "--model.net.init_args.config.ablation 'D' contradicts the checkpoint" in text
    assert "model.net.init_args.config.ablation = 'G'" in text


@pytest.mark.slow
def test_ckpt_path_last_rebuilds_the_checkpoint_model(trained: Path, tmp_path: Path) -> None:
    """A D checkpoint tested under a G config is rebuilt as D (its hyper-parameters win)."""
    config = write_tiny_config(tmp_path, _cache(trained))
    main(["fit", "--config", str(config), "--model.net.config.ablation", "D"])
    test = ["test", "--config", str(config), "--ckpt_path", "last", "--trainer.logger", "false"]
    for extra in ([], ["--model.net.config.ablation", "D"]):
        cli = lightning_cli([*test, *extra])
        assert cli.model.net.config.ablation == "D" and not cli.model.net.config.multimodal
        assert cli.model.net(next(iter(cli.datamodule.test_dataloader()))).traj.shape[1] == 1


def test_user_errors_print_one_line_and_debug_shows_the_traceback(capsys) -> None:
    text = _fails(["simulate", "--duration_s", "-5"], capsys)
    assert text == "error: duration_s = -5.0 is not allowed: expected > 0 simulated seconds"
    with pytest.raises(ConfigError):
        main(["simulate", "--duration_s", "-5", "--debug"])


def test_unknown_scenario_names_the_choices(capsys) -> None:
    from safecast.cli.commands import SCENARIOS
    from safecast.sim import PRESETS

    text = _fails(["simulate", "--scenario", "rush_hour"], capsys)
    assert "Expected a typing.Literal['us101', 'congested', 'free_flow']. Got value: rush_hour" in text
    assert set(SCENARIOS) == set(PRESETS)  # the parser's names, which need no SUMO


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--data.init_args.batch_size", "0", "data.batch_size = 0 is not allowed"),
        ("--data.init_args.num_workers", "-1", "data.num_workers = -1 is not allowed"),
        ("--model.optimizer.init_args.lr", "-0.1", "model.optimizer: Invalid learning rate: -0.1"),
        ("--model.scheduler.init_args.T_0", "0", "model.scheduler: Expected positive integer T_0"),
        ("--model.pretrain_epochs", "-1", 'key "model.pretrain_epochs": Not of type NonNegative'),
        ("--trainer.max_epochs", "-5", "`max_epochs` must be a non-negative integer or -1"),
    ],
)
def test_numeric_settings_are_validated(trained: Path, option, value, message, capsys) -> None:
    assert message in _fails(["fit", "--config", str(trained), option, value], capsys)


def _cache(config: Path) -> Path:
    """The cache folder of a tiny config (shared, so nothing is simulated twice)."""
    return Path(yaml.safe_load(config.read_text())["data"]["init_args"]["cache_dir"])


def _fresh(trained: Path, root: Path) -> Path:
    """The tiny config with its outputs in the empty folder ``root`` (the cache shared)."""
    return write_tiny_config(root, _cache(trained))


def test_empty_training_split_names_the_split(trained: Path, tmp_path: Path, capsys) -> None:
    config = _fresh(trained, tmp_path)
    argv = ["fit", "--config", str(config), "--data.init_args.split_fractions", "[0, 0.5, 0.5]"]
    text = _fails(argv, capsys)
    assert "the train split has no samples" in text


def _nan_loss(monkeypatch: pytest.MonkeyPatch) -> None:
    real = losses.forecast_loss

    def poisoned(*args, **kwargs):
        parts = real(*args, **kwargs)
        return {**parts, "loss": parts["loss"] * float("nan")}

    monkeypatch.setattr(losses, "forecast_loss", poisoned)


@pytest.mark.slow  # it fits
def test_nonfinite_loss_stops_naming_the_samples(
    trained: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    _nan_loss(monkeypatch)
    text = _fails(["fit", "--config", str(_fresh(trained, tmp_path))], capsys)
    assert "non-finite training loss at epoch 0, batch 0" in text
    assert "vehicle" in text and "frame" in text and "more" in text


@pytest.mark.slow  # it fits
def test_nonfinite_loss_skip_counts_the_batches(trained: Path, tmp_path: Path, monkeypatch):
    _nan_loss(monkeypatch)
    config = write_tiny_config(tmp_path, _cache(trained))
    main(["fit", "--config", str(config), "--model.nonfinite_loss", "skip"])
    last = torch.load(tmp_path / "out" / "checkpoints" / "last.ckpt", weights_only=False)
    assert last["optimizer_states"][0]["state"] == {}  # every batch skipped: Adam never stepped
    metrics = (tmp_path / "out" / "csv" / "version_0" / "metrics.csv").read_text()
    assert "train/skipped_batches" in metrics.splitlines()[0]


def test_gradient_norm_is_logged(trained: Path) -> None:
    header = (trained.parent / "out" / "csv" / "version_0" / "metrics.csv").read_text()
    assert "train/grad_norm" in header.splitlines()[0]


@pytest.mark.slow
def test_point_forecast_may_differ_from_the_checkpoint(trained: Path) -> None:
    """An evaluation choice, not a weight: the command line's point forecast wins, and scores
    a different trajectory than the checkpoint's most probable mode."""
    scored = {}
    for kind in ("mode", "mixture_mean"):
        argv = ["test", "--config", str(trained), "--ckpt_path", "last"]
        cli = lightning_cli(
            [*argv, "--model.evaluation.point_forecast", kind, "--trainer.logger", "false"]
        )
        assert cli.model.evaluation.point_forecast == kind
        scored[kind] = float(cli.trainer.callback_metrics["test/ade"])
    assert scored["mode"] != scored["mixture_mean"]


@pytest.mark.slow
def test_test_time_mirror_may_differ_from_the_checkpoint(trained: Path) -> None:
    scored = {}
    argv = ["test", "--config", str(trained), "--ckpt_path", "last", "--trainer.logger", "false"]
    for mirror in ("false", "true"):
        cli = lightning_cli([*argv, "--model.evaluation.test_time_mirror", mirror])
        assert cli.model.evaluation.test_time_mirror == (mirror == "true")
        scored[mirror] = float(cli.trainer.callback_metrics["test/ade"])
    assert scored["false"] != scored["true"]


@pytest.mark.parametrize(
    ("option", "said"),
    [
        ("--model.model.ablation=D", "--model.model.ablation moved in 0.5.0 to "
         "model.net.init_args.config.ablation"),
        ("--model.model.t_f=26", "--model.model.t_f moved in 0.5.0 to the data's time base"),
        ("--model.network=cslstm", "--model.network moved in 0.5.0 to model.net (its class_path)"),
        ("--model.cslstm.cv_anchor=true", "--model.cslstm.cv_anchor moved in 0.5.0 to "
         "model.net.init_args.config.cv_anchor with model.net safecast.models.cslstm.CSLSTM"),
        ("--model.lr=0.1", "--model.lr moved in 0.5.0 to model.optimizer.init_args.lr"),
        ("--model.rate_hz=2", "--model.rate_hz moved in 0.5.0 to the data"),
        ("--model.net.config.t_f=26", "--model.net.config.t_f: the network's t_f is the data's"),
        ("--model.net.init_args.config.dt=0.5", "the network's dt is the data's"),
    ],
)  # fmt: skip
def test_an_option_that_moved_or_is_the_datas_is_named(
    trained: Path, option: str, said: str, capsys
) -> None:
    text = _fails(["validate", "--config", str(trained), "--untrained", "true", option], capsys)
    assert text.startswith("error: ") and said in text


def test_a_config_with_a_moved_option_is_named(tmp_path: Path, capsys) -> None:
    old = tmp_path / "old.yaml"
    old.write_text("model:\n  model:\n    rss: {mu: 2.5}\n  lr: 0.001\n")
    text = _fails(["fit", "--config", "experiments/sumo.yaml", "--config", str(old)], capsys)
    assert text == f"error: {old}: model.model.rss.mu moved in 0.5.0 to model.rss.mu"


@pytest.mark.slow
def test_a_second_run_into_a_folder_stops_or_overwrites(
    trained: Path, tmp_path: Path, capsys
) -> None:
    config = _fresh(trained, tmp_path)
    main(["fit", "--config", str(config)])
    text = _fails(["fit", "--config", str(config), "--model.net.config.ablation", "D"], capsys)
    assert "already holds another run's checkpoints" in text
    assert "--ckpt_path last" in text and "--overwrite true" in text
    out = tmp_path / "out"
    earlier = [out / name for name in ("results.json", "results.md", "run.json", "report.html")]
    for path in earlier:
        path.write_text("of the earlier run")
    (out / "best.ckpt").symlink_to("checkpoints/last.ckpt")
    backup = out / "checkpoints" / "my_manual_backup.ckpt"
    backup.write_bytes((out / "checkpoints" / "last.ckpt").read_bytes())
    argv = [
        "fit",
        "--config",
        str(config),
        "--model.net.config.ablation",
        "D",
        "--overwrite",
        "true",
    ]
    text = _fails(argv, capsys)
    assert "also holds my_manual_backup.ckpt, which no checkpoint callback" in text
    assert backup.is_file() and all(path.is_file() for path in earlier)
    backup.rename(tmp_path / "my_manual_backup.ckpt")
    main(argv)
    assert not any(path.exists() for path in earlier if path.name != "run.json")
    assert not (out / "best.ckpt").is_symlink()
    assert json.loads((out / "run.json").read_text())["command"].endswith("--overwrite true")
    last = torch.load(out / "checkpoints" / "last.ckpt", weights_only=False)
    assert last["hyper_parameters"]["net"]["init_args"]["config"]["ablation"] == "D"


def test_overwrite_keeps_the_files_put_into_figures_by_hand(
    trained: Path, tmp_path: Path, caplog
) -> None:
    out = tmp_path / "out"
    (out / "checkpoints").mkdir(parents=True)
    (out / "checkpoints" / "last.ckpt").write_bytes(b"the earlier run's")
    (out / "results.json").write_text("{}")
    figures = out / "figures"
    (figures / "notes").mkdir(parents=True)
    written = ["multimodal_0.png", "multimodal_12.png", "guf_noise.png", "guf_history.png",
               "comparison.png", "rmse_horizon.png", "rmse_horizon.csv"]  # fmt: skip
    for name in [*written, "my_annotated_plot.png", "multimodal_0.png.bak"]:
        (figures / name).write_bytes(b"a figure")
    argv = ["--config", str(_fresh(trained, tmp_path)), "--overwrite", "true"]
    cli = lightning_cli(argv, run=False)
    caplog.set_level(logging.INFO, logger="safecast")
    cli.claim_folders(cli.checkpoint_folders(), None)
    assert sorted(p.name for p in figures.iterdir()) == [
        "multimodal_0.png.bak", "my_annotated_plot.png", "notes"
    ]  # fmt: skip
    assert not (out / "results.json").exists() and not (out / "checkpoints" / "last.ckpt").exists()
    assert (
        "deleted the earlier run's last.ckpt, results.json, figures/ (its figures)" in caplog.text
    )
    assert (
        f"kept {figures / 'multimodal_0.png.bak'}, {figures / 'my_annotated_plot.png'}, "
        f"{figures / 'notes'}, which no run writes" in caplog.text
    )
    (figures / "notes").rmdir()
    for name in ("multimodal_0.png.bak", "my_annotated_plot.png"):
        (figures / name).unlink()
    (figures / "guf_noise.png").write_bytes(b"a figure")
    (out / "checkpoints" / "last.ckpt").write_bytes(b"the earlier run's")
    cli.claim_folders(cli.checkpoint_folders(), None)
    assert not figures.exists()  # only a run's figures: the folder goes too


@pytest.mark.slow
def test_resuming_another_runs_checkpoint_into_a_used_folder_is_refused(
    trained: Path, tmp_path: Path, capsys
) -> None:
    config = _fresh(trained, tmp_path)
    main(["fit", "--config", str(config)])
    third = tmp_path / "out" / "checkpoints" / "last.ckpt"
    before = third.read_bytes()
    other = str(trained.parent / "out" / "checkpoints" / "last.ckpt")
    argv = ["fit", "--config", str(config), "--ckpt_path", other, "--trainer.max_epochs", "2"]
    text = _fails(argv, capsys)
    assert "already holds another run's checkpoints (best-epoch=00.ckpt, last.ckpt)" in text
    assert f"resuming {other} there would overwrite them" in text
    assert third.read_bytes() == before


@pytest.mark.slow
def test_resuming_needs_the_runs_own_options(trained: Path, tmp_path: Path, capsys) -> None:
    config = _fresh(trained, tmp_path)
    main(["fit", "--config", str(config)])
    argv = ["fit", "--config", str(config), "--ckpt_path", "last"]
    edited = yaml.safe_load(config.read_text())
    edited["model"]["optimizer"]["init_args"]["lr"] = 0.05  # the config's, not typed beside it
    config.write_text(yaml.safe_dump(edited))
    text = _fails(argv, capsys)
    assert "other options (model.optimizer.init_args.lr: 0.001 → 0.05)" in text
    edited["model"]["optimizer"]["init_args"]["lr"] = 0.001
    config.write_text(yaml.safe_dump(edited))
    text = _fails([*argv, "--data.init_args.seed", "7"], capsys)
    assert "data.init_args.seed: 42 → 7" in text
    main([*argv, "--trainer.max_epochs", "2"])  # a longer budget continues the same run


@pytest.mark.slow
def test_run_resumes_an_interrupted_main_job(trained: Path, tmp_path: Path, capsys) -> None:
    config = _fresh(trained, tmp_path)
    main(["fit", "--config", str(config)])  # the job's fit, stopped after its first epoch
    main(["run", "--config", str(config), "--trainer.max_epochs", "2", "--ckpt_path", "last"])
    last = torch.load(tmp_path / "out" / "checkpoints" / "last.ckpt", weights_only=False)
    assert last["epoch"] == 1
    assert (tmp_path / "out" / "results.json").is_file()
    assert "already holds another run's checkpoints" in _fails(
        ["run", "--config", str(config)], capsys
    )


def _test_metrics(argv: list[str], folder: Path) -> dict[str, float]:
    """``safecast test`` through the CLI, its logged test metrics read from a CSV log."""
    logger = ["--trainer.logger", "lightning.pytorch.loggers.CSVLogger",
              "--trainer.logger.save_dir", str(folder)]  # fmt: skip
    main(["test", *argv, *logger])
    rows = list(csv.DictReader(next(folder.rglob("metrics.csv")).open()))
    return {k: float(v) for row in rows for k, v in row.items() if v and k.startswith("test/")}


@pytest.mark.slow
def test_ensemble_members_from_the_command_line(trained: Path, tmp_path: Path) -> None:
    first = str(trained.parent / "out" / "checkpoints" / "last.ckpt")
    config = _fresh(trained, tmp_path)
    main(["fit", "--config", str(config), "--seed_everything", "1"])
    second = str(tmp_path / "out" / "checkpoints" / "last.ckpt")
    common = ["--config", str(trained), "--ckpt_path", first]
    alone = _test_metrics(common, tmp_path / "alone")
    both = _test_metrics(
        [*common, "--model.evaluation.ensemble_members", f"[{second}]"], tmp_path / "both"
    )
    assert set(both) == set(alone) and both["test/rmse_avg"] != alone["test/rmse_avg"]
    out = tmp_path / "pred"
    main(["predict", *common, "--model.evaluation.ensemble_members", f"[{second}]",
          "--trainer.callbacks+=safecast.training.prediction.PredictionWriter",
          f"--trainer.callbacks.output_dir={out}"])  # fmt: skip
    assert (out / "predictions.npz").is_file()


def test_run_with_an_empty_test_split_stops_before_training(
    trained: Path, tmp_path: Path, capsys
) -> None:
    config = _fresh(trained, tmp_path)
    argv = ["run", "--config", str(config), "--data.init_args.split_fractions", "[0.8, 0.2, 0]"]
    assert "the test split has no samples" in _fails(argv, capsys)
    assert not (tmp_path / "out" / "checkpoints").exists()


def test_a_file_that_is_no_checkpoint_is_named(trained: Path, tmp_path: Path, capsys) -> None:
    (tmp_path / "notes.ckpt").write_text("not a checkpoint")
    for command in ("test", "fit"):
        argv = [command, "--config", str(trained), "--ckpt_path", str(tmp_path / "notes.ckpt")]
        assert "notes.ckpt is not a checkpoint file" in _fails(argv, capsys)


def test_a_checkpoint_with_options_removed_since_is_named(tmp_path: Path, capsys) -> None:
    module = safecast_module()
    hparams = {**dict(module.hparams), "ema_decay": 0.99}
    old = tmp_path / "old.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": hparams}, old)
    text = _fails(["test", "--config", "experiments/sumo.yaml", "--ckpt_path", str(old)], capsys)
    assert "removed in 0.2.0 (model.ema_decay" in text and "retrain" in text


def test_another_split_of_the_fitted_recordings_is_refused(trained: Path, capsys) -> None:
    argv = ["test", "--config", str(trained), "--ckpt_path", "last"]
    text = _fails([*argv, "--data.init_args.split_fractions", "[0, 0, 1]"], capsys)
    assert "last.ckpt trained on" in text and "of the 96 test windows" in text
    assert "--allow_training_data true" in text
    fitted = torch.load(trained.parent / "out" / "checkpoints" / "last.ckpt", weights_only=False)
    files = fitted["callbacks"]["RunFingerprint"]["files"]
    assert files and all(len(digest) == 64 for digest in files.values())
    assert len(fitted["callbacks"]["RunFingerprint"]["tracks"]) > 10  # its training tracks


def _checkpoints(trained: Path) -> tuple[Path, Path]:
    folder = trained.parent / "out" / "checkpoints"
    return folder / "last.ckpt", next(folder.glob("best-*.ckpt"))


def test_export_and_ensemble_never_write_over_an_input_or_a_runs_checkpoint(
    trained: Path, tmp_path: Path, capsys
) -> None:
    last, best = _checkpoints(trained)
    before = last.read_bytes()
    text = _fails(["export", "--ckpt_path", str(last), "--out", str(last)], capsys)
    assert f"--out {last} is {last}, an input of this command" in text
    text = _fails(["export", "--ckpt_path", str(last), "--out", str(best)], capsys)
    assert f"--out {best} exists and is not an ONNX file" in text
    ensemble = ["ensemble", "--ckpt_path", str(best), "--members", f"[{last}]"]
    assert "an input of this command" in _fails([*ensemble, "--out", str(last)], capsys)
    other = tmp_path / "another_run_last.ckpt"
    other.write_bytes(before)
    text = _fails([*ensemble, "--out", str(other)], capsys)
    assert "exists and is not an ensemble checkpoint this command wrote" in text
    assert last.read_bytes() == before and other.read_bytes() == before


def test_a_checkpoint_of_another_network_shape_is_one_line(
    trained: Path, tmp_path: Path, capsys
) -> None:
    last, _ = _checkpoints(trained)
    checkpoint = torch.load(last, weights_only=False)
    size = len(checkpoint["state_dict"]["net.rss.values"])
    checkpoint["state_dict"]["net.rss.values"] = torch.zeros(size + 2, dtype=torch.float64)
    edited = tmp_path / "edited.ckpt"
    torch.save(checkpoint, edited)
    said = (
        f"error: --ckpt_path {edited} holds another network than the configuration builds "
        f"(net.rss.values: shape [{size + 2}] in the checkpoint, [{size}] in the network): give a "
        "checkpoint of this network, or the settings it was trained with"
    )
    commands = [
        ["test", "--config", str(trained), "--ckpt_path", str(edited)],
        ["export", "--ckpt_path", str(edited), "--out", str(tmp_path / "x.onnx")],
    ]
    for argv in commands:
        assert _said(argv, capsys)[-1] == said
    del checkpoint["state_dict"]["net.rss.values"]
    torch.save(checkpoint, edited)
    assert "(net.rss.values: not in the checkpoint)" in _said(argv, capsys)[-1]


def test_an_ensemble_of_one_run_twice_or_of_another_time_base_is_refused(
    trained: Path, tmp_path: Path, capsys
) -> None:
    last, _ = _checkpoints(trained)
    copy = tmp_path / "copy.ckpt"
    copy.write_bytes(last.read_bytes())
    out = ["--out", str(tmp_path / "ensemble.ckpt")]
    text = _fails(["ensemble", "--ckpt_path", str(last), "--members", f"[{copy}]", *out], capsys)
    assert f"{copy} and {last} hold the same network (the same weights)" in text
    text = _fails(["test", "--config", str(trained), "--ckpt_path", str(last),
                   "--model.evaluation.ensemble_members", f"[{last}]"], capsys)  # fmt: skip
    assert "hold the same network" in text
    checkpoint = torch.load(last, weights_only=False)
    checkpoint["hyper_parameters"]["net"]["init_args"]["config"]["dt"] = 0.5
    checkpoint["state_dict"] = {k: v * 2 for k, v in checkpoint["state_dict"].items()}
    torch.save(checkpoint, copy)
    text = _fails(["ensemble", "--ckpt_path", str(last), "--members", f"[{copy}]", *out], capsys)
    assert (
        f"--members: {copy} holds a different network (net.init_args.config.dt = 0.5 there, "
        "0.2 here)" in text
    )
    assert not (tmp_path / "ensemble.ckpt").exists()


def test_a_matrix_folder_holds_one_kind_of_matrix(trained: Path, tmp_path: Path, capsys) -> None:
    from safecast.runs.matrix import recorded_kind

    root = tmp_path / "ablation"
    root.mkdir()
    spec = {"argv": [], "methods": ["G", "D"], "seeds": [0], "folds": None}
    (root / "matrix.json").write_text(json.dumps(spec))
    text = _fails(["compare", "--config", str(trained), "--root", str(root)], capsys)
    assert f"--root {root} holds a ablation matrix" in text and "another --root" in text
    assert json.loads((root / "matrix.json").read_text()) == spec
    assert recorded_kind({"methods": ["safecast"], "folds": 5}) == "kfold"
    assert recorded_kind({"kind": "compare", "methods": ["G"]}) == "compare"


def test_a_matrix_json_that_is_no_json_or_no_file_is_named(
    trained: Path, tmp_path: Path, capsys
) -> None:
    root = tmp_path / "compare"
    root.mkdir()
    spec = root / "matrix.json"
    argv = ["compare", "--config", str(trained), "--root", str(root)]
    contents = [
        (b'{"kind": "compare", "argv"', "line 1: not JSON (Expecting"),
        (b"[1, 2]", "expected a JSON object"),
        (b"\xff\xfe{", "not UTF-8 text"),
    ]
    for data, said in contents:
        spec.write_bytes(data)
        [line] = _said(argv, capsys)
        assert line.startswith(f"error: record {spec}") and said in line, line
    spec.unlink()
    spec.mkdir()
    [line] = _said(argv, capsys)
    assert (
        line == f"error: --root {root}: {spec} is not a regular file; move it away or give "
        "another --root"
    )
    assert spec.is_dir() and not any(spec.iterdir())


def _apolloscape_checkpoint(folder: Path) -> Path:
    """A checkpoint of the ApolloScape model (6 future steps at 2 Hz), untrained."""
    argv = ["--config", "experiments/apolloscape.yaml", "--trainer.default_root_dir", str(folder)]
    module = lightning_cli(argv, run=False).model
    path = folder / "apollo.ckpt"
    checkpoint = {"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams),
                  "pytorch-lightning_version": lightning.__version__}  # fmt: skip
    torch.save(checkpoint, path)
    return path


@pytest.mark.parametrize("command", ["figures", "guf-gradient"])
def test_a_checkpoint_of_other_data_asks_for_its_config(command: str, tmp_path: Path, capsys):
    checkpoint = _apolloscape_checkpoint(tmp_path)  # and no --config: the SUMO default data
    lines = _said([command, "--ckpt_path", str(checkpoint)], capsys)
    assert lines[-1] == (
        f"error: --ckpt_path {checkpoint} forecasts 6 steps of 0.5 s, the data 25 steps of 0.2 s; "
        "it was trained on other data: give its data config (--config experiments/<name>.yaml)"
    )


def _said(argv: list[str], capsys: pytest.CaptureFixture[str]) -> list[str]:
    """The non-empty output lines of a command that stops with status 2."""
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    captured = capsys.readouterr()
    return [line.strip() for line in (captured.out + captured.err).splitlines() if line.strip()]


APOLLO_YAML = ["--config", "experiments/apolloscape.yaml"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([*APOLLO_YAML, "--model.evaluation.horizons_s", "[1.0, 4.0]"],
         "horizons_s: 4 s needs 8 future steps at the data's 2 Hz, but its windows hold 6"),
        ([*APOLLO_YAML, "--model.evaluation.horizons_s", "[1.25]"],
         "1.25 s falls on no future point at the data's 2 Hz; give multiples of 0.5 s"),
        (["--config", "experiments/ngsim.yaml", "--data.init_args.window.fut_len", "6"],
         "5 s needs 25 future steps at the data's 5 Hz, but its windows hold 6"),
    ],
    ids=["apolloscape 4 s", "apolloscape 1.25 s", "ngsim 6 future points"],
)  # fmt: skip
def test_horizons_off_the_models_future_are_named_at_start_up(
    argv: list[str], message: str, tmp_path: Path, capsys
) -> None:
    lines = _said(["fit", *argv, "--trainer.default_root_dir", str(tmp_path)], capsys)
    assert lines[-1].startswith("error: ") and message in lines[-1]
    assert "Traceback" not in " ".join(lines)


def test_test_horizons_past_the_checkpoints_future_are_named(trained: Path, capsys) -> None:
    argv = ["test", "--config", str(trained), "--ckpt_path", "last"]
    lines = _said([*argv, "--model.evaluation.horizons_s", "[1.0, 10.0]"], capsys)
    assert "10 s needs 50 future steps at the data's 5 Hz, but its windows hold 25" in (lines[-1])


@pytest.mark.parametrize(
    ("budget", "refused"),
    [
        (["--trainer.max_epochs", "-1"],
         "trainer.max_epochs = -1 with no trainer.max_steps or trainer.max_time trains forever"),
        (["--trainer.max_epochs", "null", "--trainer.max_steps", "-1"],
         "trainer.max_epochs = null with no trainer.max_steps or trainer.max_time trains "
         "Lightning's default of 1000 epochs"),
        (["--trainer.max_epochs", "0"], "trainer.max_epochs = 0 trains nothing"),
        (["--trainer.max_epochs", "0", "--trainer.max_steps", "5"],
         "trainer.max_epochs = 0 trains nothing"),
        (["--trainer.max_steps", "0"], "trainer.max_steps = 0 trains nothing"),
    ],
    ids=["endless", "null", "0 epochs", "0 epochs 5 steps", "0 steps"],
)  # fmt: skip
def test_a_fit_without_a_finite_budget_is_refused(trained: Path, budget, refused) -> None:
    argv = ["--config", str(trained), *budget]
    with pytest.raises(ConfigError) as error:
        lightning_cli(argv, run=False)  # run=False: the old code would train forever
    assert (
        str(error.value) == f"{refused}: set trainer.max_epochs >= 1 (or a trainer.max_steps > "
        "0 or trainer.max_time budget)"
    )


@pytest.mark.parametrize(
    "budget",
    [["--trainer.max_epochs", "-1", "--trainer.max_steps", "2"],
     ["--trainer.max_epochs", "null", "--trainer.max_steps", "2"],
     ["--trainer.max_epochs", "-1", "--trainer.max_time", "00:00:00:01"]],
    ids=["endless 2 steps", "null 2 steps", "endless 1 s"],
)  # fmt: skip
def test_a_fit_with_a_finite_budget_is_accepted(trained: Path, budget) -> None:
    argv = ["--config", str(trained), *budget]
    assert lightning_cli(argv, run=False).trainer.max_steps == (
        -1 if "--trainer.max_time" in budget else 2
    )


@pytest.mark.parametrize(
    "argv",
    [
        ["fit", "--config", "experiments/sumo.yaml", "--bogus", "1"],
        ["fit", "--config", "experiments/sumo.yaml", "--model.optimizer.init_args.lr", "abc"],
        ["data-stats", "--data.init_args.batch_size", "x"],
        ["simulate", "--bogus", "1"],
        ["evaluate-apolloscape"],
        ["ablation", "--config", "experiments/sumo.yaml", "--methods"],
    ],
    ids=lambda argv: " ".join(argv[:1] + argv[-2:]),
)
def test_a_parser_error_is_one_line_and_where_the_options_are(argv: list[str], capsys) -> None:
    lines = _said(argv, capsys)
    assert len(lines) == 2 and lines[0].startswith("error: "), lines
    assert lines[1] == f"safecast {argv[0]} --help lists the options"


def test_a_config_with_a_yaml_error_or_none_is_named(tmp_path: Path, capsys) -> None:
    bad, empty, including = tmp_path / "bad.yaml", tmp_path / "empty.yaml", tmp_path / "inc.yaml"
    bad.write_text("trainer:\n  max_epochs: [1\n")
    empty.write_text("# nothing yet\n")
    including.write_text("config: empty.yaml\n")
    [line] = _said(["fit", "--config", str(bad)], capsys)
    assert line == (
        f"error: {bad}, line 3, column 1: not valid YAML: expected ',' or ']', but got "
        "'<stream end>' (while parsing a flow sequence from line 2, column 15)"
    )
    for config in (empty, including):
        [line] = _said(["fit", "--config", str(config)], capsys)
        assert line == f"error: {empty} is empty: a config is a YAML mapping of options"


@pytest.mark.parametrize(
    ("data", "byte"),
    [("trainer:\n  max_epochs: 1\n".encode("utf-16"), "0xff"),
     ("# réglages\ntrainer:\n  max_epochs: 1\n".encode("latin-1"), "0xe9")],
    ids=["utf-16", "latin-1"],
)  # fmt: skip
def test_a_config_that_is_not_utf8_is_named(data: bytes, byte: str, tmp_path: Path, capsys):
    config = tmp_path / "config.yaml"
    config.write_bytes(data)
    [line] = _said(["fit", "--config", str(config)], capsys)
    assert line == (
        f"error: {config}, line 1: not UTF-8 text (byte {byte}); save the file as UTF-8"
    )


def test_fold_subset_without_folds_says_it_needs_folds(tmp_path: Path, capsys) -> None:
    argv = ["ablation", "--config", "experiments/sumo.yaml", "--fold_subset", "0"]
    [line] = _said([*argv, "--trainer.default_root_dir", str(tmp_path)], capsys)
    assert (
        line == "error: --fold_subset 0 picks folds of a k-fold: it needs --folds (e.g. "
        "--folds 5 --fold_subset 0,1)"
    )


def test_predict_without_a_writer_is_refused(trained: Path, capsys) -> None:
    [line] = _said(["predict", "--config", str(trained), "--ckpt_path", "last"], capsys)[-1:]
    assert "`safecast predict` writes nothing without a writer" in line
    assert "--trainer.callbacks+=safecast.training.prediction.PredictionWriter" in line


def test_the_challenge_writer_checks_its_blocks_before_writing(
    trained: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "pred"
    argv = ["predict", "--config", str(trained), "--ckpt_path", "last",
            "--trainer.callbacks+=safecast.training.prediction.PredictionWriter",
            f"--trainer.callbacks.output_dir={out}",
            "--trainer.callbacks.apolloscape=true"]  # fmt: skip
    line = _said(argv, capsys)[-1]
    assert "cannot hold them; set --data.init_args.stride to 50" in line
    assert not out.exists() or not any(out.iterdir())  # the retry is not refused as non-empty


def _fitting_trainer(folder: Path) -> SimpleNamespace:
    """What ``InterruptReport`` reads of a trainer fitting in epoch 1 with a best and a last
    checkpoint in ``folder``."""
    (folder / "best-epoch=00.ckpt").write_text("")
    (folder / "last.ckpt").write_text("")
    best = ModelCheckpoint(dirpath=folder, filename="best-{epoch:02d}", monitor="val/rmse_avg")
    best.best_model_path = str(folder / "best-epoch=00.ckpt")
    last = ModelCheckpoint(dirpath=folder, filename="last")
    last.best_model_path = str(folder / "last.ckpt")
    return SimpleNamespace(
        checkpoint_callbacks=[best, last], state=SimpleNamespace(fn=TrainerFn.FITTING),
        current_epoch=1, global_step=6,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("stop", "name"), [(SIGTERMException(), "SIGTERM"), (KeyboardInterrupt(), "Ctrl-C (SIGINT)")]
)
def test_the_interrupt_report_names_last_ckpt(tmp_path: Path, stop, name) -> None:
    trainer = _fitting_trainer(tmp_path)
    with pytest.warns(UserWarning) as said:
        InterruptReport().on_exception(trainer, None, stop)
    assert str(said[0].message) == (
        f"{name} at epoch 1, step 6: that epoch's progress is lost; {tmp_path / 'last.ckpt'} "
        "holds the last finished epoch; resume with --ckpt_path last"
    )


def test_ctrl_c_during_fit_exits_130(monkeypatch, capsys) -> None:
    def lightning_fit(argv: list[str]) -> None:
        try:  # what Lightning's trainer does with a KeyboardInterrupt
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            sys.exit(1)

    monkeypatch.setattr(importlib.import_module("safecast.cli.main"), "dispatch", lightning_fit)
    with pytest.raises(SystemExit) as stop:
        main(["fit"])
    assert stop.value.code == 130
    assert "stopped by Ctrl-C (SIGINT)" in capsys.readouterr().out


CTRL_C_PROBE = """
import importlib, runpy
main = importlib.import_module("safecast.cli.main")
def interrupted(argv):  # a Ctrl-C that lands while a dataclass is built during an import
    exec("raise KeyboardInterrupt")
main.dispatch = interrupted
runpy.run_module("safecast.cli", run_name="__main__", alter_sys=True)
"""


@pytest.mark.slow
def test_ctrl_c_while_importing_exits_130_from_python_m(tmp_path: Path) -> None:
    """``python -m safecast.cli``: a Ctrl-C caught in ``exec``'d code made CPython exit by
    SIGINT (-2) after the Ctrl-C line."""
    (tmp_path / "ctrl_c_probe.py").write_text(CTRL_C_PROBE)
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    run = subprocess.run([sys.executable, "-m", "ctrl_c_probe", "fit"], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert run.returncode == 130, run.stderr[-2000:]
    assert run.stdout.strip() == "stopped by Ctrl-C (SIGINT)" and "Traceback" not in run.stderr


def test_ctrl_c_anywhere_in_main_exits_130(monkeypatch, capsys) -> None:
    def failing(argv: list[str]) -> None:
        raise ConfigError("a bad setting")

    def interrupted(text: str) -> None:
        raise KeyboardInterrupt  # Ctrl-C while the error line is printed

    main_module = importlib.import_module("safecast.cli.main")
    monkeypatch.setattr(main_module, "dispatch", failing)
    monkeypatch.setattr(main_module, "say_error", interrupted)
    with pytest.raises(SystemExit) as stop:
        main(["fit"])
    assert stop.value.code == 130
    assert "stopped by Ctrl-C (SIGINT)" in capsys.readouterr().out


def test_test_prints_the_datasets_table_and_where_every_metric_is(trained: Path, capsys) -> None:
    main(["test", "--config", str(trained), "--ckpt_path", "last"])
    out = capsys.readouterr().out
    table = out[out.index("RMSE (m) per horizon, test split") :]
    assert "SafeCast" in table and "Constant velocity" in table and "AVG" in table
    assert "every metric: in " in out and "metrics.csv" in out
    assert "Test metric" not in out  # Lightning's table of every metric, only with --verbose


def test_ensemble_without_members_writes_one_network_weights_only(
    trained: Path, tmp_path: Path
) -> None:
    last, _ = _checkpoints(trained)
    out = tmp_path / "shipped.ckpt"
    main(["ensemble", "--ckpt_path", str(last), "--out", str(out)])
    shipped, full = torch.load(out, weights_only=False), torch.load(last, weights_only=False)
    assert "optimizer_states" not in shipped and shipped["hyper_parameters"]["ensemble_size"] == 0
    assert out.stat().st_size < last.stat().st_size
    assert all(torch.equal(v, full["state_dict"][k]) for k, v in shipped["state_dict"].items())
    assert shipped["callbacks"]["RunFingerprint"]["tracks"]  # the guard still knows its data
    main(["ensemble", "--ckpt_path", str(last), "--out", str(out)])  # its own output: replaced


def test_an_ensemble_never_holds_one_network_twice(trained: Path, tmp_path: Path, capsys) -> None:
    last, best = _checkpoints(trained)  # one epoch: best and last hold the same weights
    out = ["--out", str(tmp_path / "e.ckpt")]
    text = _fails(["ensemble", "--ckpt_path", str(last), "--members", f"[{best}]", *out], capsys)
    assert "hold the same network (the same weights)" in text
    checkpoint = torch.load(last, weights_only=False)
    other = {k: v + 1 if v.is_floating_point() else v for k, v in checkpoint["state_dict"].items()}
    torch.save({**checkpoint, "state_dict": other}, tmp_path / "other.ckpt")
    pair = tmp_path / "pair.ckpt"
    main(["ensemble", "--ckpt_path", str(last), "--members", f"[{tmp_path / 'other.ckpt'}]",
          "--out", str(pair)])  # fmt: skip
    again = ["ensemble", "--ckpt_path", str(pair), "--members", f"[{tmp_path / 'other.ckpt'}]"]
    assert "hold the same network" in _fails([*again, *out], capsys)  # already a member


def test_zero_epochs_only_from_an_initial_checkpoint(trained: Path) -> None:
    last, _ = _checkpoints(trained)
    argv = ["--config", str(trained), "--trainer.max_epochs", "0"]
    with pytest.raises(ConfigError, match=r"trainer\.max_epochs = 0 trains nothing"):
        lightning_cli(argv, run=False)
    cli = lightning_cli([*argv, "--model.init_checkpoint", str(last)], run=False)
    assert cli.trainer.max_epochs == 0  # the zero_shot method: the start tested as it is


def test_a_fine_tuning_never_validates_on_what_its_start_trained_on(
    trained: Path, tmp_path: Path, capsys
) -> None:
    last, _ = _checkpoints(trained)
    argv = ["fit", "--config", str(trained), "--model.init_checkpoint", str(last),
            "--trainer.default_root_dir", str(tmp_path / "tuned"),
            "--data.init_args.seed", "7"]  # fmt: skip
    text = _fails(argv, capsys)  # another split of the same recording: val holds its training
    assert re.search(r"model\.init_checkpoint \S+last\.ckpt trained on \d+ of the \d+ val "
                     r"windows .*--allow_training_data true", text), text  # fmt: skip
    assert not (tmp_path / "tuned").exists()  # refused before anything was written
