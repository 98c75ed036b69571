"""``safecast`` command line.

``fit | validate | test | predict`` are LightningCLI subcommands over :class:`SafeCastModule`
and any :class:`TrajectoryDataModule` (``--config experiments/<name>.yaml``, command-line
overrides as ``--model.lr 3e-4``); ``run`` is the main job (fit, test on the best checkpoint,
report; orchestrated in ``safecast.runs.experiment``); ``simulate``, ``data-stats`` and ``params``
are data/model tools.
"""

from __future__ import annotations

import difflib
import json
import logging
import math
import os
import shlex
import signal
import sys
import warnings
from argparse import ArgumentError
from dataclasses import replace
from pathlib import Path
from typing import Any, Literal

import jsonargparse
from lightning.fabric.utilities.exceptions import MisconfigurationException
from lightning.pytorch.utilities.exceptions import SIGTERMException
from rich.logging import RichHandler
from rich.markup import escape
from rich.table import Table

import safecast
from safecast.core.errors import ConfigError, TrainingError
from safecast.core.io import check_output_file, check_output_folder, is_checkpoint_file
from safecast.data.errors import DataFormatError
from safecast.data.stats import dataset_stats, print_stats
from safecast.models.safecast import SafeCast, SafeCastConfig, parameter_table
from safecast.runs.experiment import (
    console,
    load_module,
    run_experiment,
    run_matrix_command,
)
from safecast.training.cli import lightning_cli, tool_cli


class ArgumentParser(jsonargparse.ArgumentParser):
    """The tools' parser: a bad option raises ``ArgumentError`` (``main`` prints it as one
    line) instead of printing the usage text."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **{"exit_on_error": False, **kwargs})


def simulate_cmd(argv: list[str]) -> None:
    """Run SUMO and write the default recordings (cached by their settings)."""
    from safecast.sim import PRESETS, simulate

    parser = ArgumentParser(prog="safecast simulate", description=simulate_cmd.__doc__)
    parser.add_argument("--scenario", type=str, default="congested", help=f"{sorted(PRESETS)}")
    parser.add_argument("--seeds", type=list[int], default=[1, 2, 3])
    parser.add_argument("--duration_s", type=float, default=900.0)
    parser.add_argument("--demand_main", type=float | None, default=None, help="veh/h")
    parser.add_argument("--out_dir", type=str | None, default=None)
    args = parser.parse_args(argv)
    if args.scenario not in PRESETS:
        raise ConfigError(f"--scenario {args.scenario!r}: choose one of {sorted(PRESETS)}")
    changes = {"seeds": tuple(args.seeds), "duration_s": args.duration_s}
    if args.demand_main is not None:
        changes["demand_main"] = args.demand_main
    scenario = replace(PRESETS[args.scenario], **changes)
    paths = simulate(scenario, Path(args.out_dir) if args.out_dir else None)
    for path in paths:
        console.print(f"[green]recording[/green] {path}")


def data_stats_cmd(argv: list[str]) -> None:
    """Preprocess a dataset (cached) and print its statistics."""
    dm = tool_cli(argv, lambda parser: None, "safecast data-stats").datamodule
    dm.prepare_data()
    print_stats(dataset_stats(dm), console)


def run_cmd(argv: list[str]) -> None:
    """The main job: fit, test the best checkpoint beside constant velocity, print the table."""
    run_experiment(argv)


def ablation_cmd(argv: list[str]) -> None:
    """Paper Table "ablation" as a resumable matrix: methods A-G and -RSS × seeds, mean ± std,
    Δ vs G and a paired verdict per method (``<root>/ablation.md``, ``.csv``, ``.png``)."""
    run_matrix_command(argv, "ablation")


def compare_cmd(argv: list[str]) -> None:
    """SafeCast beside SafeCast-small, CS-LSTM and constant velocity on one split
    (``<root>/compare.md``: metrics, parameters, ms per 128-batch)."""
    run_matrix_command(argv, "compare")


def cv_cmd(argv: list[str]) -> None:
    """k-fold cross-validation by recording (``--folds 5``): SafeCast and SafeCast-small beside
    both constant-velocity references, mean ± std over folds (``<root>/cv.md``)."""
    run_matrix_command(argv, "cv")


def evaluate_apolloscape_cmd(argv: list[str]) -> None:
    """Score an ApolloScape challenge result file by the challenge's rules."""
    from safecast.evaluation.apolloscape import evaluate, read_considered, read_points

    parser = ArgumentParser(
        prog="safecast evaluate-apolloscape", description=evaluate_apolloscape_cmd.__doc__
    )
    parser.add_argument("--gt", type=str, required=True, help="ground-truth trajectory file")
    parser.add_argument("--result", type=str, required=True, help="result file (5 columns)")
    parser.add_argument(
        "--objects", type=str | None, default=None,
        help="considered_objects.txt: per block (line), the ids scored in it; default: all",
    )  # fmt: skip
    parser.add_argument("--json", type=str | None, default=None, help="also write the scores here")
    args = parser.parse_args(argv)
    if args.json:
        check_output_file(args.json, "--json")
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


def export_cmd(argv: list[str]) -> None:
    """Export a checkpoint's network for deployment (ONNX, dynamic batch/history/agent axes)."""
    from safecast.runs.export import export_onnx, unrolled_history

    parser = ArgumentParser(prog="safecast export", description=export_cmd.__doc__)
    parser.add_argument("--ckpt_path", type=str, required=True)
    parser.add_argument("--format", type=str, default="onnx", help="onnx (the only one)")
    parser.add_argument("--out", type=str | None, default=None, help="default: <ckpt>.onnx")
    parser.add_argument(
        "--single_pass", type=bool, default=False,
        help="export the network's single pass although the checkpoint's evaluation adds "
        "test-time mirroring or ensemble members (the graph's forecasts then differ from test's)",
    )  # fmt: skip
    parser.add_argument(
        "--history_steps", type=int, default=16,
        help="CS-LSTM only (its recurrence is unrolled): the graph's fixed number of history "
        "steps; SafeCast's graph takes any",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.format != "onnx":
        raise ConfigError(f"--format {args.format!r}: only 'onnx' is supported")
    if args.history_steps < 2:
        raise ConfigError(f"--history_steps {args.history_steps}: expected an integer >= 2")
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
    parser = ArgumentParser(prog="safecast params", description=params_cmd.__doc__)
    parser.add_argument("--model", type=SafeCastConfig, default=SafeCastConfig())
    config = parser.instantiate(parser.parse_args(argv)).model
    for variant in ("full", "small"):
        rows = parameter_table(SafeCast(replace(config, variant=variant)))
        table = Table(title=f"SafeCast ({variant}) parameters")
        table.add_column("block")
        table.add_column("parameters", justify="right")
        for name, count in rows:
            table.add_row(name, f"{count:,}")
        console.print(table)


def plot_sample_cmd(argv: list[str]) -> None:
    """Draw one sample (target red, neighbours blue, history solid, future dashed) to PNG."""
    from safecast.data.plot import plot_from_datamodule

    def arguments(parser: ArgumentParser) -> None:
        parser.add_argument("--split", type=Literal["train", "val", "test"], default="test")
        parser.add_argument("--index", type=int, default=0, help="sample index in that split")
        parser.add_argument("--out", type=str, default="sample.png")

    cli = tool_cli(argv, arguments, "safecast plot-sample")
    out = check_output_file(cli.config.out, "--out")
    cli.datamodule.prepare_data()
    path = plot_from_datamodule(cli.datamodule, cli.config.split, cli.config.index, out)
    console.print(f"wrote {path}")


def figures_cmd(argv: list[str]) -> None:
    """The paper's figures from a checkpoint: mixture heat maps, GUF noise (and its σ over
    training, from the CSV logs of the checkpoint's run), two checkpoints side by side, RMSE vs
    horizon (PNGs in --out)."""
    from safecast.reporting import figures

    def arguments(parser: ArgumentParser) -> None:
        parser.add_argument("--ckpt_path", type=str, required=True)
        parser.add_argument(
            "--compare_ckpt", type=str | None, default=None,
            help="a second checkpoint to draw beside the first",
        )  # fmt: skip
        parser.add_argument("--labels", type=list[str], default=["SafeCast", "other"])
        parser.add_argument("--scenes", type=int, default=3)
        parser.add_argument("--pick", type=str, default="error", help=f"one of {figures.PICKS}")
        parser.add_argument(
            "--out", type=str | None, default=None,
            help="default: <checkpoint>.figures/ beside the checkpoint file",
        )  # fmt: skip

    cli = tool_cli(argv, arguments, "safecast figures")
    options, dm = cli.config, cli.datamodule
    if options.scenes < 1:
        raise ConfigError(f"--scenes {options.scenes}: expected an integer >= 1")
    module = load_module(options.ckpt_path)
    default = Path(options.ckpt_path).resolve().with_suffix(".figures")
    out = check_output_folder(options.out or default, "--out")
    dm.prepare_data()
    dm.setup("test")
    compare = None
    if options.compare_ckpt:
        compare = (load_module(options.compare_ckpt), options.labels)
    rows, written = figures.write_figures(
        module, dm.datasets["test"], module.config.dt, out, options.scenes, options.pick,
        compare, run=Path(options.ckpt_path).resolve().parent.parent,
    )  # fmt: skip
    console.print(f"test scenes {rows} ({options.pick}); wrote " + ", ".join(map(str, written)))


def guf_gradient_cmd(argv: list[str]) -> None:
    """Measure what drives a checkpoint's GUF noise: the training loss's gradient per log σ."""
    from itertools import islice

    from safecast.reporting.tables import gradient_markdown
    from safecast.runs.guf import gradient_record, guf_gradients, write_gradient_record
    from safecast.training.module import load_network

    def arguments(parser: ArgumentParser) -> None:
        parser.add_argument("--ckpt_path", type=str, required=True)
        parser.add_argument("--batches", type=int, default=20, help="training batches to average")
        parser.add_argument(
            "--mse", type=bool, default=False,
            help="the pre-training objective (MSE of the ground-truth mode) instead of the NLL",
        )  # fmt: skip
        parser.add_argument(
            "--record", type=str, default=None,
            help="a folder to write the gradients to (guf_gradient_<objective>.json), for the "
            "guf-gradient table of safecast tables",
        )  # fmt: skip

    cli = tool_cli(argv, arguments, "safecast guf-gradient")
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
    """Write one checkpoint that tests as the ensemble of several runs of the same network."""
    from safecast.runs.ensemble import is_ensemble_checkpoint, write_ensemble

    parser = ArgumentParser(prog="safecast ensemble", description=ensemble_cmd.__doc__)
    parser.add_argument("--ckpt_path", type=str, required=True, help="the first run's checkpoint")
    parser.add_argument("--members", type=list[str], required=True, help="the other runs'")
    parser.add_argument("--out", type=str, required=True, help="the ensemble checkpoint")
    args = parser.parse_args(argv)
    out = check_output_file(
        args.out, "--out", [args.ckpt_path, *args.members],
        (is_ensemble_checkpoint, "an ensemble checkpoint this command wrote"),
    )  # fmt: skip
    out = write_ensemble(args.ckpt_path, args.members, out)
    console.print(f"ensemble of {1 + len(args.members)} networks: {out}", highlight=False)


def tables_cmd(argv: list[str]) -> None:
    """Regenerate the results tables of the README and docs/ from the committed records."""
    from safecast.reporting import published

    parser = ArgumentParser(prog="safecast tables", description=tables_cmd.__doc__)
    parser.add_argument("--repo", type=Path, default=Path("."), help="repository root")
    parser.add_argument(
        "--check", type=bool, default=False,
        help="write nothing; exit 1 listing the tables that differ from their records",
    )  # fmt: skip
    parser.add_argument(
        "--collect", type=Path | None, default=None,
        help="first copy the records of this matrix or run folder (no checkpoints) to --to",
    )  # fmt: skip
    parser.add_argument("--to", type=Path | None, default=None, help="record folder to fill")
    args = parser.parse_args(argv)
    if args.collect is not None:
        if args.to is None:
            raise ConfigError("--collect needs --to (e.g. docs/results/<name>)")
        written = published.collect(args.collect, args.to)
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


LIGHTNING_COMMANDS = {
    "fit": "train a model (--config experiments/<name>.yaml; --ckpt_path last resumes)",
    "validate": "score a checkpoint on the validation split",
    "test": "score a checkpoint on the test split, constant velocity beside it",
    "predict": "write a checkpoint's forecasts (PredictionWriter callback)",
}
COMMANDS = {
    "run": run_cmd,
    "ablation": ablation_cmd,
    "compare": compare_cmd,
    "cv": cv_cmd,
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


USER_ERRORS = (
    ConfigError,
    DataFormatError,
    TrainingError,
    FileNotFoundError,
    MisconfigurationException,
)
"""Errors caused by the input or the settings: printed as one line (``--debug`` or
``SAFECAST_DEBUG=1`` shows the traceback). Any other exception is a bug and keeps its
traceback."""


SIGTERM_STATUS = 128 + int(signal.SIGTERM)
"""Exit status of a command stopped by SIGTERM (143, as the shell reports a killed process)."""
SIGINT_STATUS = 128 + int(signal.SIGINT)
"""Exit status of a command stopped by Ctrl-C (130, as the shell reports it)."""


def main(argv: list[str] | None = None) -> None:
    """Entry point: runs the command; a user error or a bad option prints one line (a bad
    option a second one: where the options are listed) and exits with status 2, a SIGTERM
    stops it with status 143 and Ctrl-C with 130 (after ``fit`` said what it lost)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv or os.environ.get("SAFECAST_DEBUG", "") not in ("", "0")
    argv = [a for a in argv if a != "--debug"]
    try:
        dispatch(argv)
    except SIGTERMException:
        console.print("[bold red]stopped by SIGTERM[/bold red]", highlight=False)
        raise SystemExit(SIGTERM_STATUS) from None
    except KeyboardInterrupt:
        stopped_by_ctrl_c()
    except SystemExit as stop:
        # Lightning's fit turns Ctrl-C into sys.exit(1), the status of a failed command
        if isinstance(stop.__context__, KeyboardInterrupt):
            stopped_by_ctrl_c()
        raise
    except Exception as error:
        if debug:
            raise
        parsing = user_error(error, (ArgumentError,))
        if parsing is not None:
            say_error(" ".join(str(parsing).split()))
            console.print(f"{help_command(argv)} lists the options", highlight=False)
            raise SystemExit(2) from None
        cause = user_error(error)
        if cause is None:
            raise
        say_error(str(cause))
        raise SystemExit(2) from None


def say_error(text: str) -> None:
    """Print ``text`` as the command's error line."""
    console.print(f"[bold red]error:[/bold red] {escape(text)}", highlight=False, soft_wrap=True)


def stopped_by_ctrl_c() -> None:
    """Say that Ctrl-C stopped the command and exit with :data:`SIGINT_STATUS`."""
    console.print("[bold red]stopped by Ctrl-C (SIGINT)[/bold red]", highlight=False)
    raise SystemExit(SIGINT_STATUS) from None


def help_command(argv: list[str]) -> str:
    """The command that lists the options of the command ``argv`` runs."""
    known = argv and (argv[0] in LIGHTNING_COMMANDS or argv[0] in COMMANDS)
    return f"safecast {argv[0]} --help" if known else "safecast --help"


def user_error(
    error: BaseException, kinds: tuple[type[BaseException], ...] = USER_ERRORS
) -> BaseException | None:
    """``error`` or the error of one of ``kinds`` (default: a user error) it wraps (jsonargparse
    re-raises errors of the classes it instantiates as a ``ValueError`` with the original as its
    cause/context); else None."""
    seen: set[int] = set()
    current: BaseException | None = error
    while current is not None and id(current) not in seen:
        if isinstance(current, kinds):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def print_usage() -> None:
    """``safecast --help``: every command with its one-line purpose."""
    title = escape("usage: safecast <command> [--help] [options]   (safecast --version)")
    table = Table(title=title, show_header=False)
    for name, purpose in purposes().items():
        table.add_row(name, purpose)
    console.print(table)


def purposes() -> dict[str, str]:
    """Every command and the first sentence of its docstring."""
    found = dict(LIGHTNING_COMMANDS)
    for name, command in COMMANDS.items():
        found[name] = " ".join((command.__doc__ or "").split("\n\n")[0].split())
    return found


def unknown_command(name: str) -> str:
    """The line for a command that does not exist, with the nearest one when there is one."""
    near = difflib.get_close_matches(name, list(purposes()), n=1, cutoff=0.6)
    hint = f" (did you mean {near[0]}?)" if near else ""
    return f"unknown command {name!r}{hint}; safecast --help lists them"


def dispatch(argv: list[str]) -> None:
    """Run one ``safecast`` command."""
    warnings.filterwarnings("ignore", "LightningCLI's args parameter", UserWarning)
    logging.basicConfig(
        level=logging.INFO, format="%(message)s", handlers=[RichHandler(console=console)]
    )
    if argv and argv[0] == "--version":
        console.print(f"safecast {safecast.__version__}", highlight=False)
        return
    if argv and argv[0] in LIGHTNING_COMMANDS:
        lightning_cli(argv)
        return
    if not argv or argv[0] in ("-h", "--help"):
        print_usage()
        raise SystemExit(0 if argv else 2)
    if argv[0] not in COMMANDS:
        raise ConfigError(unknown_command(argv[0]))
    COMMANDS[argv[0]](argv[1:])


if __name__ == "__main__":
    main()
