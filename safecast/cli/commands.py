"""The ``safecast`` commands besides Lightning's ``fit | validate | test | predict``.

Each command builds its parser from light types first and imports what it runs (torch,
Lightning, pandas, SUMO) only after parsing, so ``--help`` and a bad option answer at once. The
commands that parse the experiment's whole configuration (``run``, the matrices and the data and
model tools) have a quick help of their own options (:data:`HELP`); their full option list is
``--help full``.
"""

from __future__ import annotations

import json
import math
import shlex
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from jsonargparse import ArgumentParser

from safecast.core.console import console
from safecast.core.errors import ConfigError

if TYPE_CHECKING:
    from jsonargparse import Namespace
    from torch import nn

    from safecast.data import TrajectoryDataModule
    from safecast.training.module import SafeCastModule

SCENARIOS = ("us101", "congested", "free_flow")
"""The SUMO presets (``safecast.sim.PRESETS``), named here so that ``--help`` needs no SUMO."""
PICKS = ("index", "error", "lane_change")
"""How ``figures`` chooses its test scenes (``safecast.reporting.figures.PICKS``)."""


def parser(prog: str, description: str | None) -> ArgumentParser:
    """A command's parser: a bad option raises ``ArgumentError`` (``main`` prints it as one line)
    instead of printing the usage text."""
    return ArgumentParser(prog=f"safecast {prog}", description=description, exit_on_error=False)


def simulate_cmd(argv: list[str]) -> None:
    """Run SUMO and write the default recordings (cached by their settings)."""
    options = parser("simulate", simulate_cmd.__doc__)
    options.add_argument("--scenario", type=Literal[SCENARIOS], default="us101")
    options.add_argument("--seeds", type=list[int] | None, default=None, help="the preset's")
    options.add_argument("--duration_s", type=float | None, default=None, help="the preset's")
    options.add_argument("--demand_main", type=float | None, default=None, help="veh/h")
    options.add_argument("--out_dir", type=str | None, default=None)
    args = options.parse_args(argv)
    from safecast.sim import preset, simulate

    scenario = preset(
        args.scenario, seeds=args.seeds, duration_s=args.duration_s, demand_main=args.demand_main
    )
    for path in simulate(scenario, Path(args.out_dir) if args.out_dir else None):
        console.print(f"[green]recording[/green] {path}")


def data_stats_cmd(argv: list[str]) -> None:
    """Preprocess a dataset (cached) and print its statistics; with --compare_config, compare
    its driving with a second dataset's over the same windows (table and figure in --out)."""
    started = time.perf_counter()
    from safecast.training.cli import tool_cli

    cli = tool_cli(argv, data_stats_arguments, "safecast data-stats", data_only=True)
    if cli.config.compare_config is not None:
        compare_data(argv, cli.config, cli.datamodule, started)
        return
    from safecast.data.stats import dataset_stats, print_stats

    dm = cli.datamodule
    dm.prepare_data()
    print_stats(dataset_stats(dm), console)


def compare_data(
    argv: list[str], options: Namespace, dm: TrajectoryDataModule, started: float
) -> None:
    """``data-stats --compare_config``: every driving feature of ``dm``'s windows beside the
    second config's data's, and the distance between each pair of distributions, written to
    ``--out`` (``data_gap.csv``, ``.json``, ``.md``, ``.png``) and printed."""
    labels, config = list(options.labels), Path(options.compare_config)
    if len(labels) != 2 or len(set(labels)) != 2:
        raise ConfigError(f"--labels {labels}: expected two different names (this data, the other)")
    if not config.is_file():
        raise ConfigError(f"--compare_config {config}: no such file")
    from safecast.core.io import check_output_folder

    out = check_output_folder(options.out, "--out")
    from safecast.data import distribution_gap as gap
    from safecast.reporting.data_gap import FIGURE, gap_console, gap_figure, write_gap_record
    from safecast.training.cli import tool_cli
    from safecast.training.fingerprint import code_version, machine

    prog = "safecast data-stats --compare_config"
    other = tool_cli(["--config", str(config)], no_arguments, prog, data_only=True).datamodule
    gap.check_same_windows(dm, other, f"--compare_config {config}")
    for datamodule, name in ((dm, "the data of --config"), (other, f"--compare_config {config}")):
        datamodule.prepare_data()
        datamodule.setup()
        gap.check_has_windows(datamodule, name)
    values = [gap.feature_values(d.sets) for d in (dm, other)]
    frame = gap.gap_frame(*values, labels)
    console.print(gap_console(frame, labels))
    figure = gap_figure(values, frame, labels, out / FIGURE)
    facts = {
        "command": shlex.join(["safecast", "data-stats", *argv]),
        "labels": labels,
        "windows": gap.window_shape(dm),
        "data": {k: gap.window_counts(d.sets) for k, d in zip(labels, (dm, other), strict=True)},
        "code": code_version(),
        "machine": machine(),
        "wall_s": round(time.perf_counter() - started, 1),
    }
    written = [*write_gap_record(out, frame, facts, labels), figure]
    wrote = ", ".join(map(str, written))
    console.print(f"{facts['wall_s']:.0f} s; wrote {wrote}", highlight=False)


def run_cmd(argv: list[str]) -> None:
    """The main job: fit, test the best checkpoint beside constant velocity, print the table."""
    from safecast.runs.experiment import run_experiment

    run_experiment(argv)


def ablation_cmd(argv: list[str]) -> None:
    """Paper Table "ablation" as a resumable matrix: methods A-G and -RSS × seeds, mean ± std,
    Δ vs G and a paired verdict per method (``<root>/ablation.md``, ``.csv``, ``.png``,
    ``.html``)."""
    from safecast.runs.matrix_command import run_matrix_command

    run_matrix_command(argv, "ablation")


def compare_cmd(argv: list[str]) -> None:
    """SafeCast beside SafeCast-small, CS-LSTM and constant velocity on one split
    (``<root>/compare.md``, ``.csv``, ``.png``, ``.html``: metrics, parameters, ms per
    128-batch)."""
    from safecast.runs.matrix_command import run_matrix_command

    run_matrix_command(argv, "compare")


def kfold_cmd(argv: list[str]) -> None:
    """k-fold cross-validation by recording (``--folds 5``): SafeCast and SafeCast-small beside
    both constant-velocity references, mean ± std over folds (``<root>/kfold.md``, ``.csv``,
    ``.png``, ``.html``)."""
    from safecast.runs.matrix_command import run_matrix_command

    run_matrix_command(argv, "kfold")


def evaluate_apolloscape_cmd(argv: list[str]) -> None:
    """Score an ApolloScape challenge result file by the challenge's rules."""
    options = parser("evaluate-apolloscape", evaluate_apolloscape_cmd.__doc__)
    options.add_argument("--gt", type=str, required=True, help="ground-truth trajectory file")
    options.add_argument("--result", type=str, required=True, help="result file (5 columns)")
    options.add_argument(
        "--objects", type=str | None, default=None,
        help="considered_objects.txt: per block (line), the ids scored in it; default: all",
    )  # fmt: skip
    options.add_argument("--json", type=str | None, default=None, help="also write the scores")
    args = options.parse_args(argv)
    from rich.table import Table

    from safecast.core.io import check_output_file, is_scores_json
    from safecast.evaluation.apolloscape import evaluate, read_considered, read_points

    if args.json:
        inputs = [name for name in (args.gt, args.result, args.objects) if name]
        check_output_file(
            args.json, "--json", inputs, (is_scores_json, "an earlier scores JSON of this command")
        )
    considered = read_considered(args.objects) if args.objects else None
    names = (args.gt, args.result, args.objects or "")
    scores = evaluate(read_points(args.gt), read_points(args.result), considered, names)
    table = Table(title=f"ApolloScape challenge scores of {args.result}")
    for name in scores:
        table.add_column(name, justify="right")
    counts = ("missing_points", "scored_points")
    table.add_row(*(f"{v:.0f}" if k in counts else f"{v:.4f}" for k, v in scores.items()))
    console.print(table)
    if args.json:
        finite = {k: (v if math.isfinite(v) else None) for k, v in scores.items()}
        Path(args.json).write_text(json.dumps(finite, indent=2))
        console.print(f"wrote {args.json}")


def export_cmd(argv: list[str]) -> None:
    """Export a checkpoint's network for deployment (ONNX, dynamic batch/history/agent axes)."""
    options = parser("export", export_cmd.__doc__)
    options.add_argument("--ckpt_path", type=str, required=True)
    options.add_argument("--format", type=Literal["onnx"], default="onnx", help="the only one")
    options.add_argument("--out", type=str | None, default=None, help="default: <ckpt>.onnx")
    options.add_argument(
        "--single_pass", type=bool, default=False,
        help="export the network's single pass although the checkpoint's evaluation adds "
        "test-time mirroring or ensemble members (the graph's forecasts then differ from test's)",
    )  # fmt: skip
    options.add_argument(
        "--history_steps", type=int, default=16,
        help="CS-LSTM only (its recurrence is unrolled): the graph's fixed number of history "
        "steps; SafeCast's graph takes any",
    )  # fmt: skip
    args = options.parse_args(argv)
    if args.history_steps < 2:
        raise ConfigError(f"--history_steps {args.history_steps}: expected an integer >= 2")
    from safecast.core.io import check_output_file, is_checkpoint_file
    from safecast.runs.export import export_onnx, unrolled_history
    from safecast.training.loading import load_module

    out = check_output_file(
        args.out or Path(args.ckpt_path).with_suffix(".onnx"), "--out", [args.ckpt_path],
        (lambda path: not is_checkpoint_file(path) and path.suffix == ".onnx", "an ONNX file"),
    )  # fmt: skip
    module = load_module(args.ckpt_path)
    extra = [
        name
        for name, on in (
            ("model.evaluation.test_time_mirror", module.evaluation.test_time_mirror),
            ("ensemble members", bool(len(module.members))),
        )
        if on
    ]
    if extra and not args.single_pass:
        raise ConfigError(
            f"{args.ckpt_path} is evaluated with {' and '.join(extra)}, which an ONNX graph of "
            "the network cannot hold: export its single pass with --single_pass true (its "
            "forecasts then differ from `safecast test`'s)"
        )
    outputs = export_onnx(module.net, out, args.history_steps)
    console.print(f"ONNX model: {out} (outputs: {', '.join(outputs)})")
    if unrolled_history(module.net):
        console.print(f"history steps fixed at {args.history_steps} (--history_steps)")
    console.print(
        f"point forecast of the checkpoint: {module.evaluation.point_forecast} (computed from traj "
        "and the logits by the caller)" + (f"; left out: {', '.join(extra)}" if extra else ""),
        highlight=False,
    )


def params_cmd(argv: list[str]) -> None:
    """Print per-block parameter counts of SafeCast and SafeCast-small."""
    from rich.table import Table

    from safecast.models.safecast import SafeCast, SafeCastConfig, parameter_table

    options = parser("params", params_cmd.__doc__)
    options.add_argument("--model", type=SafeCastConfig, default=SafeCastConfig())
    config = options.instantiate(options.parse_args(argv)).model
    for variant in ("full", "small"):
        rows = parameter_table(SafeCast(replace(config, variant=variant)))
        table = Table(title=f"SafeCast ({variant}) parameters")
        table.add_column("block")
        table.add_column("parameters", justify="right")
        for name, count in rows:
            table.add_row(name, f"{count:,}")
        console.print(table)


def params_arguments(options: ArgumentParser) -> None:
    """``params``' option as its quick help shows it (its parser types it as ``SafeCastConfig``,
    which loads torch)."""
    options.add_argument(
        "--model", type=dict | None, default=None,
        help="SafeCast's configuration (a config's model.net.init_args.config) as --model.<field> "
        "value, e.g. --model.hidden 32; `safecast params --help full` lists every field",
    )  # fmt: skip


def no_arguments(options: ArgumentParser) -> None:
    """A tool that adds nothing to the experiment's options (the second data of
    ``data-stats --compare_config``)."""


def data_stats_arguments(options: ArgumentParser) -> None:
    """``data-stats``' own options: a second dataset to compare with, and where to write."""
    options.add_argument(
        "--compare_config", type=str | None, default=None,
        help="a second experiment config (e.g. experiments/sim2real.yaml): instead of the "
        "statistics, compare the driving features (speed, accelerations, jerk, headway, gap, "
        "lateral velocity, lane changes, speed oscillation) of its data's windows with this "
        "data's, each with its Wasserstein distance and KS statistic (table and figure in --out)",
    )  # fmt: skip
    options.add_argument(
        "--labels", type=list[str], default=["SUMO", "real"],
        help="names of this data and the compared data in the table and figure",
    )  # fmt: skip
    options.add_argument(
        "--out", type=str, default="outputs/data_gap",
        help="folder of the comparison: data_gap.csv, .json (the record), .md and .png",
    )  # fmt: skip


def plot_sample_arguments(options: ArgumentParser) -> None:
    """``plot-sample``'s own options."""
    options.add_argument("--split", type=Literal["train", "val", "test"], default="test")
    options.add_argument("--index", type=int, default=0, help="sample index in that split")
    options.add_argument("--out", type=str, default="sample.png")


def plot_sample_cmd(argv: list[str]) -> None:
    """Draw one sample (target red, neighbours blue, history solid, future dashed) to PNG."""
    from safecast.core.io import check_output_file, is_png
    from safecast.data.plot import plot_from_datamodule
    from safecast.training.cli import tool_cli

    cli = tool_cli(argv, plot_sample_arguments, "safecast plot-sample", data_only=True)
    dm = cli.datamodule
    # no paths: the SUMO default, whose recordings are simulated later (no PNG either)
    inputs = [*(dm.source_files() if dm.paths else []), *([dm.groups] if dm.groups else [])]
    out = check_output_file(cli.config.out, "--out", inputs, (is_png, "a PNG image"))
    dm.prepare_data()
    path = plot_from_datamodule(dm, cli.config.split, cli.config.index, out)
    console.print(f"wrote {path}")


def figures_arguments(options: ArgumentParser) -> None:
    """``figures``' own options."""
    options.add_argument("--ckpt_path", type=str, required=True)
    options.add_argument(
        "--compare_ckpt", type=str | None, default=None,
        help="a second checkpoint to draw beside the first",
    )  # fmt: skip
    options.add_argument("--labels", type=list[str], default=["SafeCast", "other"])
    options.add_argument("--scenes", type=int, default=3)
    options.add_argument("--pick", type=Literal[PICKS], default="error")
    options.add_argument(
        "--out", type=str | None, default=None,
        help="default: <checkpoint>.figures/ beside the checkpoint file",
    )  # fmt: skip


def figures_cmd(argv: list[str]) -> None:
    """The paper's figures from a checkpoint: mixture heat maps, GUF noise (and its σ over
    training, from the CSV logs of the checkpoint's run), two checkpoints side by side, RMSE vs
    horizon (PNGs in --out; the curve and the scenes from one test pass)."""
    from lightning import Trainer

    from safecast.core.io import check_output_folder
    from safecast.reporting import figures
    from safecast.training.cli import tool_cli
    from safecast.training.seen_data import check_scored

    cli = tool_cli(argv, figures_arguments, "safecast figures")
    options, dm = cli.config, cli.datamodule
    if options.scenes < 1:
        raise ConfigError(f"--scenes {options.scenes}: expected an integer >= 1")
    module = trained_on(cli.model.net, options.ckpt_path)
    compare = None
    if options.compare_ckpt:
        compare = (trained_on(cli.model.net, options.compare_ckpt), options.labels)
    if not options.get("allow_training_data"):  # its scenes and curve are test scores
        networks = [("--ckpt_path", options.ckpt_path)]
        networks += [("--compare_ckpt", options.compare_ckpt)] if compare else []
        check_scored(dm, "test", networks, cli.options or {})
    default = Path(options.ckpt_path).resolve().with_suffix(".figures")
    out = check_output_folder(options.out or default, "--out")
    quiet = {"logger": False, "enable_checkpointing": False, "enable_model_summary": False}
    Trainer(**quiet, enable_progress_bar=False).test(module, datamodule=dm, verbose=False)
    rows, written = figures.write_figures(
        module, dm.datasets["test"], module.net.config.dt, out, options.scenes, options.pick,
        compare, run=Path(options.ckpt_path).resolve().parent.parent,
    )  # fmt: skip
    console.print(f"test scenes {rows} ({options.pick}); wrote " + ", ".join(map(str, written)))


def trained_on(net: nn.Module, path: str) -> SafeCastModule:
    """The module of the checkpoint ``path`` (``training.loading.load_module``), whose time base
    must be the data's (``net``: the configuration's network, on it): another is one line naming
    both and asking for the checkpoint's data config (the SUMO default data, with no
    ``--config``, is often not it)."""
    from safecast.training.checkpoints import check_time_base
    from safecast.training.loading import load_module

    module = load_module(path)
    hint = "it was trained on other data: give its data config (--config experiments/<name>.yaml)"
    check_time_base(path, "--ckpt_path", {"hyper_parameters": module.hparams}, net, hint)
    return module


def guf_gradient_arguments(options: ArgumentParser) -> None:
    """``guf-gradient``'s own options."""
    options.add_argument("--ckpt_path", type=str, required=True)
    options.add_argument("--batches", type=int, default=20, help="training batches to average")
    options.add_argument(
        "--mse", type=bool, default=False,
        help="the pre-training objective (MSE of the ground-truth mode) instead of the NLL",
    )  # fmt: skip
    options.add_argument(
        "--record", type=str, default=None,
        help="a folder to write the gradients to (guf_gradient_<objective>.json), for the "
        "guf-gradient table of safecast tables",
    )  # fmt: skip


def guf_gradient_cmd(argv: list[str]) -> None:
    """Measure what drives a checkpoint's GUF noise: the training loss's gradient per log σ."""
    from itertools import islice

    from safecast.reporting.tables import gradient_markdown
    from safecast.runs.guf import gradient_record, guf_gradients, write_gradient_record
    from safecast.training.checkpoints import load_network
    from safecast.training.cli import tool_cli

    cli = tool_cli(argv, guf_gradient_arguments, "safecast guf-gradient")
    trained_on(cli.model.net, cli.config.ckpt_path)
    load_network(cli.config.ckpt_path, "--ckpt_path", cli.model.net)
    cli.datamodule.prepare_data()
    cli.datamodule.setup("fit")
    batches = list(islice(iter(cli.datamodule.train_dataloader()), cli.config.batches))
    rows = guf_gradients(cli.model, batches, nll=not cli.config.mse)
    objective = "MSE" if cli.config.mse else "NLL"
    command = shlex.join(["safecast", "guf-gradient", *argv])
    record = gradient_record(rows, len(batches), objective, command, cli.config.ckpt_path)
    console.print(gradient_markdown([record]))
    if cli.config.record:
        console.print(f"wrote {write_gradient_record(Path(cli.config.record), record)}")


def ensemble_cmd(argv: list[str]) -> None:
    """Write one checkpoint that tests as the ensemble of several runs of the same network,
    weights only (with no --members: one run's network alone), needing no other file."""
    options = parser("ensemble", ensemble_cmd.__doc__)
    options.add_argument("--ckpt_path", type=str, required=True, help="the first run's checkpoint")
    options.add_argument("--members", type=list[str], default=[], help="the other runs'")
    options.add_argument("--out", type=str, required=True, help="the ensemble checkpoint")
    args = options.parse_args(argv)
    from safecast.core.io import check_output_file
    from safecast.runs.ensemble import is_ensemble_checkpoint, write_ensemble

    out = check_output_file(
        args.out, "--out", [args.ckpt_path, *args.members],
        (is_ensemble_checkpoint, "an ensemble checkpoint this command wrote"),
    )  # fmt: skip
    out = write_ensemble(args.ckpt_path, args.members, out)
    size = f"ensemble of {1 + len(args.members)} networks" if args.members else "one network"
    console.print(f"{size}, weights only: {out}", highlight=False)


def tables_cmd(argv: list[str]) -> None:
    """Regenerate the results tables of the README and docs/ from the committed records."""
    options = parser("tables", tables_cmd.__doc__)
    options.add_argument("--repo", type=Path, default=Path("."), help="repository root")
    options.add_argument(
        "--check", type=bool, default=False,
        help="write nothing; exit 1 listing the tables that differ from their records",
    )  # fmt: skip
    options.add_argument(
        "--collect", type=Path | None, default=None,
        help="first copy the records of this matrix or run folder (no checkpoints) to --to",
    )  # fmt: skip
    options.add_argument("--to", type=Path | None, default=None, help="record folder to fill")
    args = options.parse_args(argv)
    from safecast.reporting.docs_tables import engine as published

    if args.collect is not None:
        if args.to is None:
            raise ConfigError("--collect needs --to (e.g. docs/results/<name>)")
        written = published.copy_records(args.collect, args.to)
        console.print(f"{len(written)} record file(s) in {args.to}", highlight=False)
    stale = published.refresh(args.repo, check=args.check)
    for name in stale:
        console.print(f"{'stale' if args.check else 'rewritten'}: {name}", highlight=False)
    undeclared, declared = published.undeclared_tables(args.repo)
    console.print(
        f"{declared} table(s) hand-copied from runs that kept no records (declared)",
        highlight=False,
    )
    for place in undeclared:
        console.print(
            f"{place}: a table of numbers that no record makes; generate it or declare it "
            f"with {published.HAND_COPIED} why -->",
            highlight=False,
        )
    if args.check and (stale or undeclared):
        raise SystemExit(1)


COMMANDS: dict[str, Callable[[list[str]], None]] = {
    "run": run_cmd,
    "ablation": ablation_cmd,
    "compare": compare_cmd,
    "kfold": kfold_cmd,
    "simulate": simulate_cmd,
    "data-stats": data_stats_cmd,
    "params": params_cmd,
    "plot-sample": plot_sample_cmd,
    "evaluate-apolloscape": evaluate_apolloscape_cmd,
    "export": export_cmd,
    "figures": figures_cmd,
    "tables": tables_cmd,
    "guf-gradient": guf_gradient_cmd,
    "ensemble": ensemble_cmd,
}
"""Every command besides Lightning's, by name."""
TOOL_ARGUMENTS: dict[str, Callable[[ArgumentParser], None]] = {
    "data-stats": data_stats_arguments,
    "plot-sample": plot_sample_arguments,
    "figures": figures_arguments,
    "guf-gradient": guf_gradient_arguments,
}
"""The data and model tools that read the experiment's configuration, with their own options."""
MATRICES = ("ablation", "compare", "kfold")
"""The matrix commands."""
OWN_HELP: dict[str, Callable[[ArgumentParser], None]] = {"params": params_arguments}
"""Commands whose parser loads torch, with the options their quick help shows."""
