"""The CLI refuses what a checkpoint or a run shows to be wrong (issue: "Nothing lost,
nothing silent", CLI and training guards): a checkpoint contradicting the options, of another
network or other data, scored on its own training windows, an ensemble holding one network
twice, a second run into a used folder, empty splits, non-finite losses — each as one clear
line. Most read ``trained``, the tiny SUMO config fitted once for the module."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import lightning
import pytest
import torch
import yaml

from safecast.cli import main
from safecast.core.errors import ConfigError
from safecast.training import losses
from safecast.training.cli import lightning_cli
from tests.cli_errors import error_lines, error_text
from tests.module_factory import safecast_module
from tests.tiny_config import fresh_tiny_config, tiny_cache, write_tiny_config


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory, sumo_cache: Path) -> Path:
    """A tiny config with one fitted epoch (last.ckpt exists)."""
    root = tmp_path_factory.mktemp("guards")
    config = write_tiny_config(root, sumo_cache)
    main(["fit", "--config", str(config)])
    return config


@pytest.fixture
def refitted(trained: Path, tmp_path: Path) -> Path:
    """A fresh copy of the tiny config in ``tmp_path``, fitted once (one epoch) into its own
    folder: the run a test then continues, resumes or writes over."""
    config = fresh_tiny_config(trained, tmp_path)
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


def test_test_and_predict_need_a_checkpoint(trained: Path, capsys) -> None:
    """Even beside the run's last.ckpt: the checkpoint to score is never guessed."""
    for command in ("test", "predict", "validate"):
        text = error_text([command, "--config", str(trained)], capsys)
        assert "needs --ckpt_path" in text and "Traceback" not in text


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


@pytest.mark.parametrize(
    "option", ["--model.net.init_args.config.ablation", "--model.net.config.ablation"]
)
def test_model_option_contradicting_the_checkpoint_is_an_error(
    trained: Path, option: str, capsys
) -> None:
    argv = ["test", "--config", str(trained), "--ckpt_path", "last", option, "D"]
    text = error_text(argv, capsys)
    assert "--model.net.init_args.config.ablation 'D' contradicts the checkpoint" in text
    assert "model.net.init_args.config.ablation = 'G'" in text


@pytest.mark.slow
def test_ckpt_path_last_rebuilds_the_checkpoint_model(trained: Path, tmp_path: Path) -> None:
    """A D checkpoint tested under a G config is rebuilt as D (its hyper-parameters win)."""
    config = write_tiny_config(tmp_path, tiny_cache(trained))
    main(["fit", "--config", str(config), "--model.net.config.ablation", "D"])
    test = ["test", "--config", str(config), "--ckpt_path", "last", "--trainer.logger", "false"]
    for extra in ([], ["--model.net.config.ablation", "D"]):
        cli = lightning_cli([*test, *extra])
        assert cli.model.net.config.ablation == "D" and not cli.model.net.config.multimodal
        assert cli.model.net(next(iter(cli.datamodule.test_dataloader()))).traj.shape[1] == 1


def test_empty_training_split_names_the_split(trained: Path, tmp_path: Path, capsys) -> None:
    config = fresh_tiny_config(trained, tmp_path)
    argv = ["fit", "--config", str(config), "--data.init_args.split_fractions", "[0, 0.5, 0.5]"]
    text = error_text(argv, capsys)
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
    text = error_text(["fit", "--config", str(fresh_tiny_config(trained, tmp_path))], capsys)
    assert "non-finite training loss at epoch 0, batch 0" in text
    assert "vehicle" in text and "frame" in text and "more" in text


@pytest.mark.slow  # it fits
def test_nonfinite_loss_skip_counts_the_batches(trained: Path, tmp_path: Path, monkeypatch):
    _nan_loss(monkeypatch)
    config = write_tiny_config(tmp_path, tiny_cache(trained))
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


@pytest.mark.slow
def test_a_second_run_into_a_folder_stops_or_overwrites(
    refitted: Path, tmp_path: Path, capsys
) -> None:
    config = refitted
    text = error_text(["fit", "--config", str(config), "--model.net.config.ablation", "D"], capsys)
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
    text = error_text(argv, capsys)
    assert "also holds my_manual_backup.ckpt, which no checkpoint callback" in text
    assert backup.is_file() and all(path.is_file() for path in earlier)
    backup.rename(tmp_path / "my_manual_backup.ckpt")
    main(argv)
    assert not any(path.exists() for path in earlier if path.name != "run.json")
    assert not (out / "best.ckpt").is_symlink()
    assert json.loads((out / "run.json").read_text())["command"].endswith("--overwrite true")
    last = torch.load(out / "checkpoints" / "last.ckpt", weights_only=False)
    assert last["hyper_parameters"]["net"]["init_args"]["config"]["ablation"] == "D"


@pytest.mark.slow
def test_resuming_another_runs_checkpoint_into_a_used_folder_is_refused(
    trained: Path, refitted: Path, tmp_path: Path, capsys
) -> None:
    config = refitted
    third = tmp_path / "out" / "checkpoints" / "last.ckpt"
    before = third.read_bytes()
    other = str(trained.parent / "out" / "checkpoints" / "last.ckpt")
    argv = ["fit", "--config", str(config), "--ckpt_path", other, "--trainer.max_epochs", "2"]
    text = error_text(argv, capsys)
    assert "already holds another run's checkpoints (best-epoch=00.ckpt, last.ckpt)" in text
    assert f"resuming {other} there would overwrite them" in text
    assert third.read_bytes() == before


@pytest.mark.slow
def test_resuming_needs_the_runs_own_options(refitted: Path, tmp_path: Path, capsys) -> None:
    config = refitted
    argv = ["fit", "--config", str(config), "--ckpt_path", "last"]
    edited = yaml.safe_load(config.read_text())
    edited["model"]["optimizer"]["init_args"]["lr"] = 0.05  # the config's, not typed beside it
    config.write_text(yaml.safe_dump(edited))
    text = error_text(argv, capsys)
    assert "other options (model.optimizer.init_args.lr: 0.001 → 0.05)" in text
    edited["model"]["optimizer"]["init_args"]["lr"] = 0.001
    config.write_text(yaml.safe_dump(edited))
    text = error_text([*argv, "--data.init_args.seed", "7"], capsys)
    assert "data.init_args.seed: 42 → 7" in text
    main([*argv, "--trainer.max_epochs", "2"])  # a longer budget continues the same run


@pytest.mark.slow
def test_run_resumes_an_interrupted_main_job(refitted: Path, tmp_path: Path, capsys) -> None:
    config = refitted  # the job's fit, stopped after its first epoch
    main(["run", "--config", str(config), "--trainer.max_epochs", "2", "--ckpt_path", "last"])
    last = torch.load(tmp_path / "out" / "checkpoints" / "last.ckpt", weights_only=False)
    assert last["epoch"] == 1
    assert (tmp_path / "out" / "results.json").is_file()
    assert "already holds another run's checkpoints" in error_text(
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
    config = fresh_tiny_config(trained, tmp_path)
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
    config = fresh_tiny_config(trained, tmp_path)
    argv = ["run", "--config", str(config), "--data.init_args.split_fractions", "[0.8, 0.2, 0]"]
    assert "the test split has no samples" in error_text(argv, capsys)
    assert not (tmp_path / "out" / "checkpoints").exists()


def test_a_checkpoint_with_options_removed_since_is_named(tmp_path: Path, capsys) -> None:
    module = safecast_module()
    hparams = {**dict(module.hparams), "ema_decay": 0.99}
    old = tmp_path / "old.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": hparams}, old)
    text = error_text(
        ["test", "--config", "experiments/sumo.yaml", "--ckpt_path", str(old)], capsys
    )
    assert "removed in 0.2.0 (model.ema_decay" in text and "retrain" in text


def test_another_split_of_the_fitted_recordings_is_refused(trained: Path, capsys) -> None:
    argv = ["test", "--config", str(trained), "--ckpt_path", "last"]
    text = error_text([*argv, "--data.init_args.split_fractions", "[0, 0, 1]"], capsys)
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
    text = error_text(["export", "--ckpt_path", str(last), "--out", str(last)], capsys)
    assert f"--out {last} is {last}, an input of this command" in text
    text = error_text(["export", "--ckpt_path", str(last), "--out", str(best)], capsys)
    assert f"--out {best} exists and is not an ONNX file" in text
    ensemble = ["ensemble", "--ckpt_path", str(best), "--members", f"[{last}]"]
    assert "an input of this command" in error_text([*ensemble, "--out", str(last)], capsys)
    other = tmp_path / "another_run_last.ckpt"
    other.write_bytes(before)
    text = error_text([*ensemble, "--out", str(other)], capsys)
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
        assert error_lines(argv, capsys)[-1] == said
    del checkpoint["state_dict"]["net.rss.values"]
    torch.save(checkpoint, edited)
    assert "(net.rss.values: not in the checkpoint)" in error_lines(argv, capsys)[-1]


def test_an_ensemble_of_one_run_twice_or_of_another_time_base_is_refused(
    trained: Path, tmp_path: Path, capsys
) -> None:
    last, _ = _checkpoints(trained)
    copy = tmp_path / "copy.ckpt"
    copy.write_bytes(last.read_bytes())
    out = ["--out", str(tmp_path / "ensemble.ckpt")]
    text = error_text(
        ["ensemble", "--ckpt_path", str(last), "--members", f"[{copy}]", *out], capsys
    )
    assert f"{copy} and {last} hold the same network (the same weights)" in text
    text = error_text(["test", "--config", str(trained), "--ckpt_path", str(last),
                   "--model.evaluation.ensemble_members", f"[{last}]"], capsys)  # fmt: skip
    assert "hold the same network" in text
    checkpoint = torch.load(last, weights_only=False)
    checkpoint["hyper_parameters"]["net"]["init_args"]["config"]["dt"] = 0.5
    checkpoint["state_dict"] = {k: v * 2 for k, v in checkpoint["state_dict"].items()}
    torch.save(checkpoint, copy)
    text = error_text(
        ["ensemble", "--ckpt_path", str(last), "--members", f"[{copy}]", *out], capsys
    )
    assert (
        f"--members: {copy} holds a different network (net.init_args.config.dt = 0.5 there, "
        "0.2 here)" in text
    )
    assert not (tmp_path / "ensemble.ckpt").exists()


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
    lines = error_lines([command, "--ckpt_path", str(checkpoint)], capsys)
    assert lines[-1] == (
        f"error: --ckpt_path {checkpoint} forecasts 6 steps of 0.5 s, the data 25 steps of 0.2 s; "
        "it was trained on other data: give its data config (--config experiments/<name>.yaml)"
    )


def test_test_horizons_past_the_checkpoints_future_are_named(trained: Path, capsys) -> None:
    argv = ["test", "--config", str(trained), "--ckpt_path", "last"]
    lines = error_lines([*argv, "--model.evaluation.horizons_s", "[1.0, 10.0]"], capsys)
    assert "10 s needs 50 future steps at the data's 5 Hz, but its windows hold 25" in (lines[-1])


def test_predict_without_a_writer_is_refused(trained: Path, capsys) -> None:
    [line] = error_lines(["predict", "--config", str(trained), "--ckpt_path", "last"], capsys)[-1:]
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
    line = error_lines(argv, capsys)[-1]
    assert "cannot hold them; set --data.init_args.stride to 50" in line
    assert not out.exists() or not any(out.iterdir())  # the retry is not refused as non-empty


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
    text = error_text(
        ["ensemble", "--ckpt_path", str(last), "--members", f"[{best}]", *out], capsys
    )
    assert "hold the same network (the same weights)" in text
    checkpoint = torch.load(last, weights_only=False)
    other = {k: v + 1 if v.is_floating_point() else v for k, v in checkpoint["state_dict"].items()}
    torch.save({**checkpoint, "state_dict": other}, tmp_path / "other.ckpt")
    pair = tmp_path / "pair.ckpt"
    main(["ensemble", "--ckpt_path", str(last), "--members", f"[{tmp_path / 'other.ckpt'}]",
          "--out", str(pair)])  # fmt: skip
    again = ["ensemble", "--ckpt_path", str(pair), "--members", f"[{tmp_path / 'other.ckpt'}]"]
    assert "hold the same network" in error_text([*again, *out], capsys)  # already a member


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
    text = error_text(argv, capsys)  # another split of the same recording: val holds its training
    assert re.search(r"model\.init_checkpoint \S+last\.ckpt trained on \d+ of the \d+ val "
                     r"windows .*--allow_training_data true", text), text  # fmt: skip
    assert not (tmp_path / "tuned").exists()  # refused before anything was written
