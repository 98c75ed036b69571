"""LightningCLI end to end on a tiny SUMO recording: fit, resume, test, predict, params."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from safecast.cli import main
from safecast.evaluation.metrics import HorizonRMSE
from safecast.safety.params import RSSParams
from safecast.training.prediction import to_dataset_frame
from tests.tiny_config import write_tiny_config

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def config(tmp_path_factory: pytest.TempPathFactory, sumo_cache: Path) -> Path:
    root = tmp_path_factory.mktemp("cli")
    return write_tiny_config(root, sumo_cache)


def _metrics_csv(config: Path) -> list[dict[str, str]]:
    import csv

    out = Path(yaml.safe_load(config.read_text())["trainer"]["default_root_dir"])
    files = sorted((out / "csv").glob("version_*/metrics.csv"))
    rows = []
    for f in files:
        with f.open() as handle:
            rows += list(csv.DictReader(handle))
    return rows


@pytest.mark.slow
def test_fit_resume_test_predict(config: Path, tmp_path: Path) -> None:
    main(["fit", "--config", str(config)])
    out = Path(yaml.safe_load(config.read_text())["trainer"]["default_root_dir"])
    last = out / "checkpoints" / "last.ckpt"
    assert last.exists()
    first = torch.load(last, map_location="cpu", weights_only=False)
    assert first["epoch"] == 0
    estimated = RSSParams.from_tuple(first["state_dict"]["rss.values"].tolist())
    assert estimated != RSSParams.highway(), "estimated from the training split"
    assert torch.equal(first["state_dict"]["net.rss.values"], first["state_dict"]["rss.values"])
    assert first["hyper_parameters"]["rss"] == RSSParams.highway().to_dict(), "hparams: configured"
    logged = yaml.safe_load((out / "csv" / "version_0" / "hparams.yaml").read_text())
    assert logged["optimizer"]["init_args"]["lr"] == 0.001  # the components as configured

    main(["fit", "--config", str(config), "--trainer.max_epochs", "2", "--ckpt_path", "last"])
    resumed = torch.load(last, map_location="cpu", weights_only=False)
    assert resumed["epoch"] == 1
    assert resumed["global_step"] > first["global_step"]
    assert torch.equal(resumed["state_dict"]["rss.values"], first["state_dict"]["rss.values"])

    main(["test", "--config", str(config), "--ckpt_path", str(last)])
    logged = [r for r in _metrics_csv(config) if r.get("test/rmse_avg")][-1]
    assert float(logged["cv/rmse_avg"]) > 0

    pred_dir = tmp_path / "pred"
    main([
        "predict", "--config", str(config), "--ckpt_path", str(last),
        "--trainer.callbacks+=safecast.training.prediction.PredictionWriter",
        f"--trainer.callbacks.output_dir={pred_dir}",
    ])  # fmt: skip
    saved = np.load(pred_dir / "predictions.npz")
    assert saved["traj_target"].shape[1:] == (9, 25, 5)
    assert np.allclose(saved["mode_prob"].sum(1), 1.0, atol=1e-4)
    back = to_dataset_frame(
        saved["traj_target"].astype(np.float64), saved["origin"], saved["heading"]
    )
    assert np.allclose(back, saved["traj_dataset"], atol=1e-3)

    # The logged test RMSE equals a recomputation from the saved predictions.
    from safecast.training.cli import lightning_cli

    cli = lightning_cli(["--config", str(config)], run=False)
    cli.datamodule.setup("test")
    test = cli.datamodule.datasets["test"]
    fut = np.stack([test[i]["fut"] for i in range(len(test))])
    mask = np.stack([test[i]["fut_mask"] for i in range(len(test))])
    best = saved["mode_prob"].argmax(1)
    means = saved["traj_target"][np.arange(len(best)), best, :, :2]
    lat, lon = np.divmod(best, 3)
    assert means.shape == fut.shape and lat.max() <= 2 and lon.max() <= 2
    # The default point forecast is the most probable mode's mean.
    chosen = saved["traj_dataset"][np.arange(len(best)), best, :, :2]
    assert np.allclose(saved["point_dataset"], chosen, atol=1e-3)
    rmse = HorizonRMSE(5.0)
    rmse.update(torch.from_numpy(means), torch.from_numpy(fut), torch.from_numpy(mask))
    assert rmse.compute()["rmse_avg"].item() == pytest.approx(
        float(logged["test/rmse_avg"]), rel=1e-4
    )


def test_params_prints_both_variants(capsys: pytest.CaptureFixture[str]) -> None:
    main(["params"])
    text = capsys.readouterr().out
    assert "SafeCast (full)" in text and "SafeCast (small)" in text and "total" in text


def test_results_files_lead_with_the_datasets_own_metrics(tmp_path: Path) -> None:
    from safecast.reporting.tables import write_results

    values = {f"rmse_{h}s": float(h) for h in range(1, 6)} | {"rmse_avg": 3.0, "ade": 1.5}
    as_json, as_md = write_results({"model": values, "constant_velocity": values}, tmp_path)
    assert json.loads(as_json.read_text())["model"]["rmse_avg"] == 3.0
    text = as_md.read_text()
    assert text.startswith("RMSE (m) per horizon on the test split")
    assert "| Model | 1 s | 2 s | 3 s | 4 s | 5 s | AVG |" in text.splitlines()[2]
    assert "| SafeCast | 1.000 | 2.000 | 3.000 | 4.000 | 5.000 | 3.000 |" in text
    apollo = {"wsade": 1.1234567, "wsfde": 2.0, "ade_vehicle": 1.0, "rmse_1s": 0.5, "ade": 0.9}
    text = write_results({"model": apollo}, tmp_path / "apollo")[1].read_text()
    assert text.startswith("ApolloScape metrics (m): WSADE, WSFDE and ADE/FDE per class")
    assert text.splitlines()[2].startswith("| Model | WSADE | WSFDE | ADE vehicle |")
    assert "| SafeCast | 1.123 | 2.000 | 1.000 | — |" in text
    assert text.index("| WSADE |") < text.index("RMSE 1 s") < text.index("RSS violations")


@pytest.mark.parametrize(
    "configs",
    [["sumo"], ["sumo", "quick"], ["sumo", "small"], ["ngsim"], ["highd"], ["mocad"],
     ["apolloscape"], ["apolloscape", "small"]],
    ids="+".join,
)  # fmt: skip
def test_every_experiment_config_parses(configs: list[str]) -> None:
    from safecast.training.cli import lightning_cli

    argv = [a for c in configs for a in ("--config", str(REPO / "experiments" / f"{c}.yaml"))]
    cli = lightning_cli(argv, run=False)
    config = cli.model.net.config  # the time base is linked from the data
    assert config.t_f == cli.datamodule.future_steps
    assert config.dt == 1.0 / cli.datamodule.model_rate_hz
    assert cli.model.hparams.net["init_args"]["config"]["dt"] == config.dt, "the hparams record it"
    assert config.variant == ("small" if "small" in configs else "full")


@pytest.mark.parametrize(
    "before", [[], ["--config", "experiments/small.yaml", "--model.net.init_args.config", "null"]],
    ids=["dataset config", "after SafeCast-small"],
)  # fmt: skip
def test_cslstm_takes_its_own_settings_and_the_datas_time_base(before: list[str]) -> None:
    from safecast.models.cslstm import CSLSTM, CSLSTMConfig
    from safecast.training.cli import lightning_cli

    argv = [
        "--config",
        "experiments/apolloscape.yaml",
        *before,
        "--config",
        "experiments/cslstm.yaml",
    ]
    cli = lightning_cli([*argv, "--trainer.logger", "false"], run=False)
    assert isinstance(cli.model.net, CSLSTM)
    assert cli.model.net.config == CSLSTMConfig(t_f=6, dt=0.5)
    assert cli.model.rss.params.mu == 2.5  # the run's RSS parameters stay the dataset's


def test_plot_sample_and_data_stats_commands(tmp_path: Path, capsys) -> None:
    from tests.ngsim_factory import scene, write_raw

    write_raw(tmp_path / "rec.txt", scene(n_vehicles=12))
    data = [
        "--data", "NGSIMDataModule", "--data.paths", f"[{tmp_path / 'rec.txt'}]",
        "--data.cache_dir", str(tmp_path / "cache"),
    ]  # fmt: skip
    out = tmp_path / "one.png"
    main(["plot-sample", *data, "--split", "train", "--index", "3", "--out", str(out)])
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    main(["data-stats", *data])
    text = capsys.readouterr().out
    assert "Dataset statistics" in text and "vehicles" in text
    main(["plot-sample", *data, "--out", str(out)])  # an earlier PNG: replaced
    recording = (tmp_path / "rec.txt").read_bytes()
    checkpoint = tmp_path / "last.ckpt"
    checkpoint.write_bytes(b"PK\x03\x04 a checkpoint")
    for path, said in ((tmp_path / "rec.txt", "an input of this command"),
                       (checkpoint, "exists and is not a PNG image")):  # fmt: skip
        with pytest.raises(SystemExit):
            main(["plot-sample", *data, "--out", str(path)])
        text = " ".join(capsys.readouterr().out.split())
        assert f"--out {path} " in text and said in text
    assert (tmp_path / "rec.txt").read_bytes() == recording
    assert checkpoint.read_bytes() == b"PK\x03\x04 a checkpoint"


def _ngsim_config(tmp_path: Path) -> Path:
    """A config whose data is one small NGSIM file (no SUMO)."""
    from tests.ngsim_factory import scene, write_raw

    write_raw(tmp_path / "rec.txt", scene(n_vehicles=12))
    config = {
        "data": {
            "class_path": "safecast.data.NGSIMDataModule",
            "init_args": {"paths": [str(tmp_path / "rec.txt")], "cache_dir": str(tmp_path / "c")},
        }
    }
    path = tmp_path / "ngsim.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


@pytest.mark.parametrize("form", ["separate", "equals"])
def test_tools_read_the_config_as_fit_does(form: str, tmp_path: Path, capsys) -> None:
    config = _ngsim_config(tmp_path)
    option = ["--config", str(config)] if form == "separate" else [f"--config={config}"]
    main(["data-stats", *option])
    text = capsys.readouterr().out
    assert "rec" in text and "Dataset statistics" in text  # the NGSIM file, not SUMO


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("- a\n- b\n", "self.yaml: expected a YAML mapping of options, not a sequence"),
        ("config: self.yaml\n", "loop detected"),
        ("data: [unclosed\n", "self.yaml, line 2, column 1: not valid YAML: expected ',' or ']'"),
        ("dta:\n  class_path: x\n", "'dta.class_path'"),
        ("", "self.yaml is empty: a config is a YAML mapping of options"),
    ],
    ids=["list", "loop", "malformed", "typo", "empty"],
)
def test_bad_configs_stop_with_one_error(content: str, message: str, tmp_path: Path, capsys):
    (tmp_path / "self.yaml").write_text(content)
    for command in ("data-stats", "plot-sample", "fit"):
        with pytest.raises(SystemExit) as stop:
            main([command, "--config", str(tmp_path / "self.yaml")])
        assert stop.value.code == 2
        captured = capsys.readouterr()
        text = captured.out + captured.err
        assert message in text and "Traceback" not in text, command


def test_help_lists_every_command_with_its_purpose(capsys) -> None:
    from safecast.cli.main import COMMANDS, LIGHTNING_COMMANDS

    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    printed = " ".join(capsys.readouterr().out.split())
    for name in (*LIGHTNING_COMMANDS, *COMMANDS):
        assert name in printed
    assert "usage: safecast <command> [--help] [options]" in printed


def test_version_and_an_unknown_command(capsys) -> None:
    import safecast

    main(["--version"])
    assert capsys.readouterr().out.strip() == f"safecast {safecast.__version__}"
    assert safecast.__version__ not in ("", "unknown")
    with pytest.raises(SystemExit) as stop:
        main(["fitt"])
    assert stop.value.code == 2
    text = " ".join(capsys.readouterr().out.split())
    assert text == "error: unknown command 'fitt' (did you mean fit?); safecast --help lists them"
    with pytest.raises(SystemExit):
        main(["xyzzy"])
    assert "did you mean" not in capsys.readouterr().out


@pytest.mark.parametrize("command", ["run", "data-stats", "figures", "plot-sample"])
def test_usage_names_the_command(command: str, capsys) -> None:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    assert capsys.readouterr().out.startswith(f"usage: safecast {command} ")


@pytest.mark.slow
def test_predict_keeps_same_named_recordings_apart_and_never_overwrites(
    tmp_path: Path, capsys, caplog
) -> None:
    from tests.ngsim_factory import scene, write_raw

    for folder, seed in (("a", 0), ("b", 1)):
        (tmp_path / folder).mkdir()
        write_raw(tmp_path / folder / "rec.txt", scene(n_vehicles=12, seed=seed))
    paths = f"[{tmp_path / 'a' / 'rec.txt'}, {tmp_path / 'b' / 'rec.txt'}]"
    data = ["--data", "NGSIMDataModule", "--data.cache_dir", str(tmp_path / "cache"),
            "--data.paths", paths]  # fmt: skip
    out = tmp_path / "pred"
    predict = ["predict", *data, "--untrained", "true", "--trainer.logger", "false",
               "--trainer.default_root_dir", str(tmp_path / "run"),
               "--trainer.callbacks+=safecast.training.prediction.PredictionWriter",
               f"--trainer.callbacks.output_dir={out}"]  # fmt: skip
    caplog.set_level(logging.INFO, logger="safecast")
    main(predict)
    assert "predictions of " in caplog.text and str(out / "predictions.npz") in caplog.text
    saved = dict(np.load(out / "predictions.npz"))
    assert saved["recordings"].tolist() == ["a/rec", "b/rec"]
    assert set(saved["meta"][:, 0].tolist()) == {0, 1}
    with pytest.raises(SystemExit) as stop:
        main(predict)
    assert stop.value.code == 2
    text = " ".join(capsys.readouterr().out.split())
    assert "is not empty (predictions.npz)" in text and "overwrite=true" in text
    (out / "predictions.npz").write_bytes(b"stale")
    main([*predict, "--trainer.callbacks.overwrite=true"])
    assert np.load(out / "predictions.npz")["meta"].shape == saved["meta"].shape
    (tmp_path / "file").write_text("")
    with pytest.raises(SystemExit):
        main([*predict[:-1], f"--trainer.callbacks.output_dir={tmp_path / 'file' / 'p'}"])
    assert "is a file, not a folder" in " ".join(capsys.readouterr().out.split())
    with pytest.raises(SystemExit):
        main(["plot-sample", *data, "--out", str(tmp_path / "file" / "x.png")])
    assert "is a file, not a folder" in " ".join(capsys.readouterr().out.split())


def test_one_version_source_the_citation_agrees() -> None:
    import tomllib

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    citation = yaml.safe_load((REPO / "CITATION.cff").read_text())
    assert str(citation["version"]) == project["version"]


def test_quiet_output_keeps_our_lines_and_warnings_only() -> None:
    import logging

    from safecast.cli.main import QuietFilter

    def record(name: str, level: int) -> logging.LogRecord:
        return logging.LogRecord(name, level, __file__, 1, "message", None, None)

    keep = QuietFilter().filter
    assert keep(record("safecast.data", logging.INFO))
    assert keep(record("lightning.pytorch.utilities.rank_zero", logging.WARNING))
    assert not keep(record("lightning.pytorch.utilities.rank_zero", logging.INFO))
    assert not keep(record("onnxscript", logging.INFO)) and not keep(record("wandb", 20))


def test_piped_tables_keep_their_width() -> None:
    import io

    import pandas as pd
    from rich.console import Console

    from safecast.core.console import PIPED_WIDTH
    from safecast.reporting.render import console

    wide = pd.DataFrame({f"a long column heading {k}": [1.0] for k in range(8)}, index=["row"])
    out = io.StringIO()
    Console(file=out, width=PIPED_WIDTH).print(console(wide))
    assert all(f"a long column heading {k}" in out.getvalue() for k in range(8))
    assert max(len(line) for line in out.getvalue().splitlines()) > 80


def test_help_full_is_lightnings_whole_option_list(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["fit", "--help"])
    quick = capsys.readouterr().out
    assert "--help full" in quick and "--trainer.max_epochs" not in quick
    with pytest.raises(SystemExit):
        main(["fit", "--help", "full"])
    assert "--trainer.max_epochs" in capsys.readouterr().out


def test_the_placeholder_path_names_the_option_to_set(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["data-stats", "--config", str(REPO / "experiments" / "ngsim.yaml")])
    text = " ".join(capsys.readouterr().out.split())
    assert "data.init_args.paths: /path/to/NGSIM/data: no such file or directory" in text
    assert "--data.init_args.paths '[<folder or files>]'" in text
