"""``safecast`` command line.

``fit | validate | test | predict`` are LightningCLI subcommands over :class:`SafeCastModule`
and any :class:`TrajectoryDataModule` (``--config experiments/<name>.yaml``, command-line
overrides as ``--model.lr 3e-4``); ``run`` is the main job (fit, test on the best checkpoint,
report); ``simulate``, ``data-stats`` and ``params`` are data/model tools.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import warnings
from dataclasses import replace
from pathlib import Path

from jsonargparse import ArgumentParser, Namespace, lazy_instance
from lightning.fabric.utilities.exceptions import MisconfigurationException
from lightning.pytorch.cli import LightningCLI
from omegaconf import DictConfig, OmegaConf
from rich.console import Console
from rich.logging import RichHandler
from rich.table import Table

from safecast.data import SUMODataModule, TrajectoryDataModule
from safecast.data.errors import DataFormatError
from safecast.data.stats import dataset_stats, print_stats
from safecast.errors import ConfigError, TrainingError
from safecast.model import SafeCast, SafeCastConfig, parameter_table
from safecast.report import rmse_table, write_results
from safecast.trainer_cli import lightning_cli

console = Console()


def _data_parser(prog: str, description: str) -> ArgumentParser:
    parser = ArgumentParser(prog=prog, description=description)
    parser.add_argument(
        "--config", type=str, default=None,
        help="experiment YAML; only its 'data' section is used here",
    )  # fmt: skip
    parser.add_subclass_arguments(
        TrajectoryDataModule, "data", default=lazy_instance(SUMODataModule),
        help="DataModule (default: the SUMO-simulated default dataset)",
    )  # fmt: skip
    return parser


def _merged_configs(argv: list[str]) -> tuple[DictConfig, list[str]]:
    """The ``--config`` files of ``argv`` merged in order, and the options left over."""
    configs = [argv[i + 1] for i, arg in enumerate(argv[:-1]) if arg == "--config"]
    rest = [
        a for i, a in enumerate(argv) if a != "--config" and (i == 0 or argv[i - 1] != "--config")
    ]
    return OmegaConf.merge({}, *(OmegaConf.load(c) for c in configs)), rest


def _parse_data(parser: ArgumentParser, argv: list[str]) -> tuple[TrajectoryDataModule, Namespace]:
    """Parse ``--data`` options, taking the merged ``data`` sections of every ``--config``."""
    merged, rest = _merged_configs(argv)
    data = OmegaConf.to_container(merged["data"]) if "data" in merged else None
    cfg = parser.parse_args((["--data", json.dumps(data)] if data else []) + rest)
    return parser.instantiate(cfg).data, cfg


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
    dm, _ = _parse_data(_data_parser("safecast data-stats", data_stats_cmd.__doc__), argv)
    dm.prepare_data()
    print_stats(dataset_stats(dm), console)


def fit_and_test(cli: LightningCLI) -> tuple[dict[str, dict[str, float]], str | None]:
    """Fit, then test the best checkpoint (validation RMSE AVG); returns results and its path."""
    cli.trainer.fit(cli.model, datamodule=cli.datamodule)
    checkpoint = cli.trainer.checkpoint_callback
    best = checkpoint.best_model_path if checkpoint and checkpoint.best_model_path else None
    cli.trainer.test(cli.model, datamodule=cli.datamodule, ckpt_path=best)
    return cli.model.test_results, best


def link_best(best: Path, link: Path) -> None:
    """Point ``link`` (``<default_root_dir>/best.ckpt``) at the checkpoint ``run`` tested, so
    later commands (``make sim2real``, fine-tuning) need not guess among ``best-*.ckpt``."""
    if link.is_symlink() or link.exists():
        link.unlink()
    link.symlink_to(os.path.relpath(best.resolve(), link.parent.resolve()))


def write_run_report(
    cli: LightningCLI, results: dict[str, dict[str, float]], best: Path, root: Path
) -> Path:
    """``<root>/report.html`` of a finished run: results beside CV, learning curves, figures
    of the best checkpoint (two largest-error test scenes, GUF noise, RMSE vs horizon)."""
    from lightning.pytorch.loggers import CSVLogger

    from safecast import figures
    from safecast.html_report import write_report

    module = _load_module(str(best))
    rows, drawn = figures.write_figures(
        module.net, cli.datamodule.datasets["test"], module.config.dt, root / "figures"
    )
    csv_log = next(
        (
            Path(lg.log_dir) / "metrics.csv"
            for lg in cli.trainer.loggers
            if isinstance(lg, CSVLogger)
        ),
        None,
    )
    config = root / "config.yaml"
    sizes = ", ".join(f"{name} {len(ds)}" for name, ds in cli.datamodule.datasets.items())
    return write_report(
        root / "report.html", f"SafeCast run: {root}", results,
        config.read_text() if config.is_file() else "", csv_log, drawn,
        notes=[f"samples per split: {sizes}", f"tested checkpoint: {best}",
               f"figures: test scenes {rows} (largest ADE)"],
    )  # fmt: skip


def run_cmd(argv: list[str]) -> None:
    """The main job: fit, test the best checkpoint beside constant velocity, print the table."""
    cli = lightning_cli(argv, run=False)
    results, best = fit_and_test(cli)
    horizons = cli.model.hparams.horizons_s
    root = Path(cli.trainer.default_root_dir)
    as_json, as_md = write_results(results, horizons, root)
    if best:
        link_best(Path(best), root / "best.ckpt")
        report = write_run_report(cli, results, Path(best), root)
        console.print(f"report: {report}")
    console.print(rmse_table(results, horizons, "RMSE (m) on the test split"))
    console.print(f"results: {as_md} and {as_json}")
    checkpoint = cli.trainer.checkpoint_callback
    console.print(f"checkpoints: {checkpoint.dirpath if checkpoint else None} (best: {best})")
    for logger in cli.trainer.loggers:
        console.print(f"dashboard ({type(logger).__name__}): {logger.save_dir}")


MATRIX_OPTIONS = {
    "--methods": "method keys (ablation: A-G,noRSS; compare: safecast,small,cslstm)",
    "--seeds": "comma-separated seeds (default 0,1,2 for ablation, 0 for compare and cv)",
    "--root": "matrix folder (default <trainer.default_root_dir>/<ablation|compare>)",
    "--launcher": "inline (default) or submitit",
    "--cluster": "submitit cluster: local, slurm or debug (default: SLURM when available)",
    "--timeout_min": "submitit job time limit in minutes",
    "--slurm_partition": "SLURM partition",
    "--gpus_per_node": "GPUs per SLURM job (one DDP rank per GPU)",
    "--folds": "cv only: number of folds of the k-fold by recording (default 5)",
}


def _split_matrix_options(argv: list[str]) -> tuple[dict[str, str], list[str]]:
    """The matrix's own ``--option value`` pairs, and the LightningCLI options left over."""
    own: dict[str, str] = {}
    rest: list[str] = []
    args = iter(argv)
    for arg in args:
        key, eq, value = arg.partition("=")
        if key in MATRIX_OPTIONS:
            own[key[2:]] = value if eq else next(args, "")
        else:
            rest.append(arg)
    return own, rest


def _default_root_dir(argv: list[str]) -> Path:
    """``trainer.default_root_dir`` of the configs, or as given on the command line, read
    without building the experiment."""
    merged, rest = _merged_configs(argv)
    root = OmegaConf.select(merged, "trainer.default_root_dir", default=".")
    for i, arg in enumerate(rest):
        key, eq, value = arg.partition("=")
        if key == "--trainer.default_root_dir":
            root = value if eq else rest[i + 1]
    return Path(root)


def _matrix_cmd(argv: list[str], kind: str) -> None:
    from safecast import matrix, matrix_report

    if "-h" in argv or "--help" in argv:
        console.print(f"usage: safecast {kind} --config <dataset>.yaml [matrix options] "
                      "[LightningCLI options]")  # fmt: skip
        for key, text in MATRIX_OPTIONS.items():
            console.print(f"  {key:18} {text}")
        return
    own, rest = _split_matrix_options(argv)
    defaults = matrix.KINDS[kind]
    methods = matrix.parse_methods(own.get("methods", ""), defaults.methods)
    seeds_text = own.get("seeds", defaults.seeds)
    folds = int(own.get("folds", 5)) if kind == "cv" else None
    try:
        seeds = [int(s) for s in seeds_text.split(",") if s.strip()]
    except ValueError:
        raise ConfigError(f"--seeds {seeds_text!r}: expected comma-separated integers") from None
    root = Path(own.get("root") or _default_root_dir(rest) / kind)
    launcher = matrix.Launcher(
        kind=own.get("launcher", "inline"),
        cluster=own.get("cluster"),
        timeout_min=int(own.get("timeout_min", 24 * 60)),
        slurm_partition=own.get("slurm_partition"),
        gpus_per_node=int(own.get("gpus_per_node", 0)),
    )
    group = f"{kind}-{root.name}"
    cells = matrix.run_matrix(rest, root, methods, seeds, launcher, group, folds)
    reference = defaults.reference
    if kind == "ablation":
        path = matrix_report.write_report(root, cells, reference, "ablation")
    elif kind == "cv":
        path = root / "cv.md"
        path.write_text(matrix_report.kfold_markdown(root, cells))
    else:
        from safecast.compare import markdown

        path = root / "compare.md"
        path.write_text(markdown(rest, root, cells, reference))
    from safecast.html_report import write_matrix_report

    page = write_matrix_report(
        path.with_suffix(".html"), f"safecast {kind}: {root}", path.read_text(),
        [str(c.folder(Path(".")) / "report.html") for c in cells], path.with_suffix(".png"),
    )  # fmt: skip
    console.print(path.read_text())
    console.print(f"written: {path}, {page} (and the cells under {root})")


def ablation_cmd(argv: list[str]) -> None:
    """Paper Table "ablation" as a resumable matrix: methods A-G and -RSS × seeds, mean ± std,
    Δ vs G and a paired verdict per method (``<root>/ablation.md``, ``.csv``, ``.png``)."""
    _matrix_cmd(argv, "ablation")


def compare_cmd(argv: list[str]) -> None:
    """SafeCast beside SafeCast-small, CS-LSTM and constant velocity on one split
    (``<root>/compare.md``: metrics, parameters, ms per 128-batch)."""
    _matrix_cmd(argv, "compare")


def cv_cmd(argv: list[str]) -> None:
    """k-fold cross-validation by recording (``--folds 5``): SafeCast and SafeCast-small beside
    both constant-velocity references, mean ± std over folds (``<root>/cv.md``)."""
    _matrix_cmd(argv, "cv")


def evaluate_apolloscape_cmd(argv: list[str]) -> None:
    """Score an ApolloScape challenge result file by the challenge's rules."""
    from safecast.apollo_eval import evaluate, read_object_ids, read_points

    parser = ArgumentParser(
        prog="safecast evaluate-apolloscape", description=evaluate_apolloscape_cmd.__doc__
    )
    parser.add_argument("--gt", type=str, required=True, help="ground-truth trajectory file")
    parser.add_argument("--result", type=str, required=True, help="result file (5 columns)")
    parser.add_argument(
        "--objects", type=str | None, default=None,
        help="object ids to score: one per line, or a prediction_test.txt-style file",
    )  # fmt: skip
    parser.add_argument("--json", type=str | None, default=None, help="also write the scores here")
    args = parser.parse_args(argv)
    objects = read_object_ids(args.objects) if args.objects else None
    scores = evaluate(
        read_points(args.gt), read_points(args.result), objects, names=(args.gt, args.result)
    )
    table = Table(title=f"ApolloScape challenge scores of {args.result}")
    for name in scores:
        table.add_column(name, justify="right")
    table.add_row(*(f"{v:.4f}" if k != "missing_points" else f"{v:.0f}" for k, v in scores.items()))
    console.print(table)
    if args.json:
        Path(args.json).write_text(json.dumps(scores, indent=2))


def export_cmd(argv: list[str]) -> None:
    """Export a checkpoint's network for deployment (ONNX, dynamic batch/history/agent axes)."""
    from safecast.export import export_onnx

    parser = ArgumentParser(prog="safecast export", description=export_cmd.__doc__)
    parser.add_argument("--ckpt_path", type=str, required=True)
    parser.add_argument("--format", type=str, default="onnx", help="onnx (the only one)")
    parser.add_argument("--out", type=str | None, default=None, help="default: <ckpt>.onnx")
    args = parser.parse_args(argv)
    if args.format != "onnx":
        raise ConfigError(f"--format {args.format!r}: only 'onnx' is supported")
    module = _load_module(args.ckpt_path)
    out = Path(args.out) if args.out else Path(args.ckpt_path).with_suffix(".onnx")
    outputs = export_onnx(module.net, out)
    console.print(f"ONNX model: {out} (outputs: {', '.join(outputs)})")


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

    parser = _data_parser("safecast plot-sample", plot_sample_cmd.__doc__)
    parser.add_argument("--split", type=str, default="test", help="train, val or test")
    parser.add_argument("--index", type=int, default=0, help="sample index in that split")
    parser.add_argument("--out", type=str, default="sample.png")
    dm, options = _parse_data(parser, argv)
    dm.prepare_data()
    path = plot_from_datamodule(dm, options.split, options.index, Path(options.out))
    console.print(f"wrote {path}")


def _load_module(path: str):
    """The ``SafeCastModule`` of the checkpoint ``path`` in eval mode, on the CPU."""
    from safecast.lit import SafeCastModule

    if not Path(path).is_file():
        raise ConfigError(f"checkpoint {path} is not a file")
    return SafeCastModule.load_from_checkpoint(path, map_location="cpu").eval()


def figures_cmd(argv: list[str]) -> None:
    """The paper's figures from a checkpoint: mixture heat maps, GUF noise, two checkpoints side
    by side, RMSE vs horizon (PNGs in --out)."""
    from safecast import figures

    parser = _data_parser("safecast figures", figures_cmd.__doc__)
    parser.add_argument("--ckpt_path", type=str, required=True)
    parser.add_argument("--compare_ckpt", type=str | None, default=None,
                        help="a second checkpoint to draw beside the first")  # fmt: skip
    parser.add_argument("--labels", type=list[str], default=["SafeCast", "other"])
    parser.add_argument("--scenes", type=int, default=3)
    parser.add_argument("--pick", type=str, default="error", help=f"{figures.PICKS}")
    parser.add_argument("--out", type=str | None, default=None,
                        help="default: figures/ beside the checkpoint's folder")  # fmt: skip
    dm, options = _parse_data(parser, argv)
    module = _load_module(options.ckpt_path)
    out = Path(options.out) if options.out else Path(options.ckpt_path).parent.parent / "figures"
    dm.prepare_data()
    dm.setup("test")
    compare = None
    if options.compare_ckpt:
        compare = (_load_module(options.compare_ckpt).net, options.labels)
    rows, written = figures.write_figures(
        module.net, dm.datasets["test"], module.config.dt, out, options.scenes, options.pick,
        compare,
    )  # fmt: skip
    console.print(f"test scenes {rows} ({options.pick}); wrote " + ", ".join(map(str, written)))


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


def main(argv: list[str] | None = None) -> None:
    """Entry point: runs the command; a user error prints one line and exits with status 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv or os.environ.get("SAFECAST_DEBUG", "") not in ("", "0")
    argv = [a for a in argv if a != "--debug"]
    try:
        dispatch(argv)
    except Exception as error:
        cause = user_error(error)
        if debug or cause is None:
            raise
        console.print(f"[bold red]error:[/bold red] {cause}", highlight=False, soft_wrap=True)
        raise SystemExit(2) from None


def user_error(error: BaseException) -> BaseException | None:
    """``error`` or the user error it wraps (jsonargparse re-raises errors of the classes it
    instantiates as a ``ValueError`` with the original as its cause/context); else None."""
    seen: set[int] = set()
    current: BaseException | None = error
    while current is not None and id(current) not in seen:
        if isinstance(current, USER_ERRORS):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def print_usage() -> None:
    """``safecast --help``: every command with its one-line purpose."""
    table = Table(title="usage: safecast <command> [--help] [options]", show_header=False)
    purposes = dict(LIGHTNING_COMMANDS)
    for name, command in COMMANDS.items():
        purposes[name] = " ".join((command.__doc__ or "").split("\n\n")[0].split())
    for name, purpose in purposes.items():
        table.add_row(name, purpose)
    console.print(table)


def dispatch(argv: list[str]) -> None:
    """Run one ``safecast`` command."""
    warnings.filterwarnings("ignore", "LightningCLI's args parameter", UserWarning)
    logging.basicConfig(
        level=logging.INFO, format="%(message)s", handlers=[RichHandler(console=console)]
    )
    if argv and argv[0] in LIGHTNING_COMMANDS:
        lightning_cli(argv)
        return
    if not argv or argv[0] not in COMMANDS:
        print_usage()
        raise SystemExit(0 if argv and argv[0] in ("-h", "--help") else 2)
    COMMANDS[argv[0]](argv[1:])


if __name__ == "__main__":
    main()
