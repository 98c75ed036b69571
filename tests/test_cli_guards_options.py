"""The CLI refuses at start-up what its options and configs alone show to be wrong (issue:
"Nothing lost, nothing silent", CLI guards): out-of-range settings, options that moved,
parser and YAML errors, endless budgets, horizons off the data, folders under a file, a
--ckpt_path that names no checkpoint, a matrix folder of another kind — each as one clear line,
with the traceback behind --debug. No test here fits: the config is the tiny SUMO one,
never trained."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from safecast.cli import main
from safecast.core.errors import ConfigError
from safecast.training.cli import lightning_cli
from tests.cli_errors import error_lines, error_text
from tests.tiny_config import fresh_tiny_config, write_tiny_config


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory, sumo_cache: Path) -> Path:
    """The tiny SUMO config, never fitted (its output folder is empty)."""
    return write_tiny_config(tmp_path_factory.mktemp("options"), sumo_cache)


def test_evaluating_best_or_hpc_is_refused(tiny: Path, tmp_path: Path, capsys) -> None:
    (tmp_path / "hpc_ckpt_1.ckpt").write_bytes(b"")  # an hpc file skipped the seen-data guard
    for command in ("test", "validate", "predict"):
        for name in ("best", "hpc"):
            argv = [command, "--config", str(tiny), "--ckpt_path", name,
                    "--trainer.default_root_dir", str(tmp_path)]  # fmt: skip
            [line] = error_lines(argv, capsys)
            assert line == (
                f"error: --ckpt_path {name}: `safecast {command}` takes the checkpoint file to "
                "score (a run's best.ckpt, say) or 'last'"
            )


@pytest.mark.parametrize("command", ["fit", "validate", "data-stats"])
def test_a_root_or_cache_folder_at_or_under_a_file_is_named(
    command: str, tiny: Path, tmp_path: Path, capsys
) -> None:
    file = tmp_path / "notes.txt"
    file.write_text("a file")
    given = {"fit": ["--config", str(tiny)], "data-stats": [],  # data-stats: the SUMO default
             "validate": ["--config", str(tiny), "--untrained", "true"]}  # fmt: skip
    for option in ("trainer.default_root_dir", "data.init_args.cache_dir"):
        for path in (file, file / "sub"):
            argv = [command, *given[command], f"--{option}", str(path)]
            lines = error_lines(argv, capsys)
            assert lines[-1] == f"error: {option} {path}: {file} is a file, not a folder", lines


def test_ckpt_path_last_without_checkpoint_is_an_error(
    tmp_path: Path, sumo_cache: Path, capsys
) -> None:
    config = write_tiny_config(tmp_path, sumo_cache)
    text = error_text(["test", "--config", str(config), "--ckpt_path", "last"], capsys)
    assert "no last*.ckpt in" in text and str(tmp_path / "out" / "checkpoints") in text


def test_missing_checkpoint_file_is_an_error(tiny: Path, tmp_path: Path, capsys) -> None:
    missing = tmp_path / "nope.ckpt"
    text = error_text(["test", "--config", str(tiny), "--ckpt_path", str(missing)], capsys)
    assert f"--ckpt_path {missing}: no such checkpoint file" in text


def test_user_errors_print_one_line_and_debug_shows_the_traceback(capsys) -> None:
    text = error_text(["simulate", "--duration_s", "-5"], capsys)
    assert text == "error: duration_s = -5.0 is not allowed: expected > 0 simulated seconds"
    with pytest.raises(ConfigError):
        main(["simulate", "--duration_s", "-5", "--debug"])


def test_unknown_scenario_names_the_choices(capsys) -> None:
    from safecast.cli.commands import SCENARIOS
    from safecast.sim import PRESETS

    text = error_text(["simulate", "--scenario", "rush_hour"], capsys)
    assert (
        "Expected a typing.Literal['us101', 'congested', 'free_flow']. Got value: rush_hour" in text
    )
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
def test_numeric_settings_are_validated(tiny: Path, option, value, message, capsys) -> None:
    assert message in error_text(["fit", "--config", str(tiny), option, value], capsys)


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
    tiny: Path, option: str, said: str, capsys
) -> None:
    text = error_text(["validate", "--config", str(tiny), "--untrained", "true", option], capsys)
    assert text.startswith("error: ") and said in text


def test_a_config_with_a_moved_option_is_named(tmp_path: Path, capsys) -> None:
    old = tmp_path / "old.yaml"
    old.write_text("model:\n  model:\n    rss: {mu: 2.5}\n  lr: 0.001\n")
    text = error_text(["fit", "--config", "experiments/sumo.yaml", "--config", str(old)], capsys)
    assert text == f"error: {old}: model.model.rss.mu moved in 0.5.0 to model.rss.mu"


def test_overwrite_keeps_the_files_put_into_figures_by_hand(
    tiny: Path, tmp_path: Path, caplog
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
    argv = ["--config", str(fresh_tiny_config(tiny, tmp_path)), "--overwrite", "true"]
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


def test_a_file_that_is_no_checkpoint_is_named(tiny: Path, tmp_path: Path, capsys) -> None:
    (tmp_path / "notes.ckpt").write_text("not a checkpoint")
    for command in ("test", "fit"):
        argv = [command, "--config", str(tiny), "--ckpt_path", str(tmp_path / "notes.ckpt")]
        assert "notes.ckpt is not a checkpoint file" in error_text(argv, capsys)


def test_a_matrix_folder_holds_one_kind_of_matrix(tiny: Path, tmp_path: Path, capsys) -> None:
    from safecast.runs.matrix import recorded_kind

    root = tmp_path / "ablation"
    root.mkdir()
    spec = {"argv": [], "methods": ["G", "D"], "seeds": [0], "folds": None}
    (root / "matrix.json").write_text(json.dumps(spec))
    text = error_text(["compare", "--config", str(tiny), "--root", str(root)], capsys)
    assert f"--root {root} holds a ablation matrix" in text and "another --root" in text
    assert json.loads((root / "matrix.json").read_text()) == spec
    assert recorded_kind({"methods": ["safecast"], "folds": 5}) == "kfold"
    assert recorded_kind({"kind": "compare", "methods": ["G"]}) == "compare"


def test_a_matrix_json_that_is_no_json_or_no_file_is_named(
    tiny: Path, tmp_path: Path, capsys
) -> None:
    root = tmp_path / "compare"
    root.mkdir()
    spec = root / "matrix.json"
    argv = ["compare", "--config", str(tiny), "--root", str(root)]
    contents = [
        (b'{"kind": "compare", "argv"', "line 1: not JSON (Expecting"),
        (b"[1, 2]", "expected a JSON object"),
        (b"\xff\xfe{", "not UTF-8 text"),
    ]
    for data, said in contents:
        spec.write_bytes(data)
        [line] = error_lines(argv, capsys)
        assert line.startswith(f"error: record {spec}") and said in line, line
    spec.unlink()
    spec.mkdir()
    [line] = error_lines(argv, capsys)
    assert (
        line == f"error: --root {root}: {spec} is not a regular file; move it away or give "
        "another --root"
    )
    assert spec.is_dir() and not any(spec.iterdir())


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
    lines = error_lines(["fit", *argv, "--trainer.default_root_dir", str(tmp_path)], capsys)
    assert lines[-1].startswith("error: ") and message in lines[-1]
    assert "Traceback" not in " ".join(lines)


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
def test_a_fit_without_a_finite_budget_is_refused(tiny: Path, budget, refused) -> None:
    argv = ["--config", str(tiny), *budget]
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
def test_a_fit_with_a_finite_budget_is_accepted(tiny: Path, budget) -> None:
    argv = ["--config", str(tiny), *budget]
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
    lines = error_lines(argv, capsys)
    assert len(lines) == 2 and lines[0].startswith("error: "), lines
    assert lines[1] == f"safecast {argv[0]} --help lists the options"


def test_a_config_with_a_yaml_error_or_none_is_named(tmp_path: Path, capsys) -> None:
    bad, empty, including = tmp_path / "bad.yaml", tmp_path / "empty.yaml", tmp_path / "inc.yaml"
    bad.write_text("trainer:\n  max_epochs: [1\n")
    empty.write_text("# nothing yet\n")
    including.write_text("config: empty.yaml\n")
    [line] = error_lines(["fit", "--config", str(bad)], capsys)
    assert line == (
        f"error: {bad}, line 3, column 1: not valid YAML: expected ',' or ']', but got "
        "'<stream end>' (while parsing a flow sequence from line 2, column 15)"
    )
    for config in (empty, including):
        [line] = error_lines(["fit", "--config", str(config)], capsys)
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
    [line] = error_lines(["fit", "--config", str(config)], capsys)
    assert line == (
        f"error: {config}, line 1: not UTF-8 text (byte {byte}); save the file as UTF-8"
    )


def test_fold_subset_without_folds_says_it_needs_folds(tmp_path: Path, capsys) -> None:
    argv = ["ablation", "--config", "experiments/sumo.yaml", "--fold_subset", "0"]
    [line] = error_lines([*argv, "--trainer.default_root_dir", str(tmp_path)], capsys)
    assert (
        line == "error: --fold_subset 0 picks folds of a k-fold: it needs --folds (e.g. "
        "--folds 5 --fold_subset 0,1)"
    )
