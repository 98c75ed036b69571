"""Experiment orchestration behind the CLI: the main job (``safecast run``: fit, test the best
checkpoint, results, report) and the matrices (``ablation``, ``compare``, ``kfold``)."""

from __future__ import annotations

import json
import os
import shlex
import time
from pathlib import Path
from typing import Any

from lightning.pytorch.cli import LightningCLI

from safecast.core.console import console
from safecast.core.errors import ConfigError
from safecast.core.io import atomic_write_text, check_checkpoint
from safecast.reporting import render
from safecast.reporting.headline import headline, headline_title
from safecast.reporting.tables import write_results
from safecast.runs.matrix_options import MATRIX_OPTIONS
from safecast.training.cli import SafeCastCLI, lightning_cli, parsed_config
from safecast.training.fingerprint import code_version, machine
from safecast.training.module import SafeCastModule, test_results
from safecast.training.options import verbose


def load_module(path: str) -> SafeCastModule:
    """The ``SafeCastModule`` of the checkpoint ``path`` in eval mode, on the CPU; a file that
    is not a Lightning checkpoint is a ``ConfigError``."""
    check_checkpoint(path, "checkpoint")
    return SafeCastModule.load_from_checkpoint(path, map_location="cpu").eval()


def fit_and_test(
    cli: SafeCastCLI, ckpt_path: str | None = None
) -> tuple[dict[str, dict[str, float]], str | None]:
    """Fit (resuming ``ckpt_path``: a file or ``last``; guarded by ``SafeCastCLI.prepare_fit``),
    then test the best checkpoint (by the ``ModelCheckpoint``'s monitor); returns the results
    and its path."""
    resume = cli.prepare_fit(ckpt_path)
    cli.trainer.fit(cli.model, datamodule=cli.datamodule, ckpt_path=resume)
    checkpoint = cli.trainer.checkpoint_callback
    best = checkpoint.best_model_path if checkpoint and checkpoint.best_model_path else None
    logged = cli.trainer.test(
        cli.model, datamodule=cli.datamodule, ckpt_path=best, verbose=verbose()
    )[0]
    return test_results(logged), best


def link_best(best: Path, link: Path) -> None:
    """Point ``link`` (``<default_root_dir>/best.ckpt``) at the checkpoint ``run`` tested, so
    later commands (``make sim2real``, fine-tuning) need not guess among ``best-*.ckpt``."""
    if link.is_symlink() or link.exists():
        link.unlink()
    link.symlink_to(os.path.relpath(best.resolve(), link.parent.resolve()))


def write_report(
    cli: LightningCLI, results: dict[str, dict[str, float]], facts: dict[str, Any], root: Path
) -> Path:
    """``<root>/report.html`` of a finished run: what it was (``facts``), the results beside
    CV, learning curves, figures of the tested checkpoint (two largest-error test scenes, GUF
    noise and its σ over the run's epochs, RMSE vs horizon)."""
    from lightning.pytorch.loggers import CSVLogger

    from safecast.reporting import figures
    from safecast.reporting.html import write_report_page

    module = cli.model.cpu().eval()
    rows, drawn = figures.write_figures(
        module, cli.datamodule.datasets["test"], module.config.dt, root / "figures", run=root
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
    facts = {**facts, "figures": f"test scenes {rows} (largest ADE)"}
    return write_report_page(
        root / "report.html", f"SafeCast run: {root}", results, facts,
        config.read_text() if config.is_file() else "", csv_log, drawn,
    )  # fmt: skip


def run_facts(cli: SafeCastCLI, argv: list[str], best: str | None, wall_s: float) -> dict[str, Any]:
    """What a run was, for ``run.json`` and the top of its report: the command, its data and
    samples per split, seed, budget, the forecast scored, the tested checkpoint, the code
    version, the wall time and the machine."""
    data = cli.datamodule
    return {
        "command": shlex.join(["safecast", "run", *argv]),
        "data": f"{type(data).__name__}: " + ", ".join(map(str, getattr(data, "paths", []) or [])),
        "samples": ", ".join(f"{name} {len(ds)}" for name, ds in data.datasets.items()),
        "seed": cli.config.get("seed_everything"),
        "budget": f"max_epochs {cli.trainer.max_epochs}, {cli.trainer.global_step} steps",
        "point forecast": cli.model.evaluation.point_forecast
        + (", test-time mirror" if cli.model.evaluation.test_time_mirror else ""),
        "tested checkpoint": best,
        "code": code_version(),
        "wall time": f"{wall_s:.0f} s",
        "machine": machine(),
    }


def run_experiment(argv: list[str]) -> None:
    """The main job: fit (``--ckpt_path last`` resumes an interrupted one), test the best
    checkpoint beside constant velocity, print the table, write ``results.{json,md}``,
    ``run.json`` (what the run was, its resolved options and what its GUF noise learned),
    ``best.ckpt`` and
    ``report.html``."""
    from safecast.reporting.figures import run_csv_logs
    from safecast.runs.guf import guf_record

    cli = lightning_cli(argv, run=False, prog="safecast run")
    cli.datamodule.setup("test")  # an empty test split stops the job before it trains
    start = time.perf_counter()
    results, best = fit_and_test(cli, cli.config.get("ckpt_path"))
    root = Path(cli.trainer.default_root_dir)
    as_json, as_md = write_results(results, root, cli.model.evaluation.point_forecast)
    facts = run_facts(cli, argv, best, time.perf_counter() - start)
    record = {**facts, "options": cli.options}  # the resolved, fingerprinted config
    if guf := guf_record(cli.model.net, run_csv_logs(root)):
        record["guf"] = guf
    atomic_write_text(root / "run.json", json.dumps(record, indent=2, default=str))
    if best:
        link_best(Path(best), root / "best.ckpt")
        report = write_report(cli, results, facts, root)
        console.print(f"report: {report}")
    console.print(render.console(headline(results), f"{headline_title(results)}, test split"))
    console.print(f"results: {as_md} and {as_json}")
    checkpoint = cli.trainer.checkpoint_callback
    console.print(f"checkpoints: {checkpoint.dirpath if checkpoint else None} (best: {best})")
    for logger in cli.trainer.loggers:
        console.print(f"dashboard ({type(logger).__name__}): {logger.save_dir}")


def run_matrix_command(argv: list[str], kind: str) -> None:
    """``safecast ablation|compare|kfold``: the matrix of ``kind`` over ``argv``, its report."""
    from safecast.reporting import matrix_tables as matrix_report
    from safecast.reporting import records
    from safecast.runs import matrix

    config = parsed_config(argv, MATRIX_OPTIONS, prog=f"safecast {kind}")
    defaults = matrix.KINDS[kind]
    methods = records.check_methods(config.methods or defaults.methods)
    seeds = list(config.seeds or defaults.seeds)
    folds = config.folds if config.folds is not None or kind != "kfold" else 5
    if folds is not None and (kind == "compare" or folds < 2):
        raise ConfigError(f"--folds {folds}: expected an integer >= 2, for kfold or ablation")
    root = Path(config.root or Path(config.trainer.default_root_dir or ".") / kind)
    if root.exists() and not root.is_dir():
        raise ConfigError(f"--root {root} is a file; expected a matrix folder")
    launcher = matrix.Launcher(
        kind=config.launcher, cluster=config.cluster, timeout_min=config.timeout_min,
        slurm_partition=config.slurm_partition, gpus_per_node=config.gpus_per_node,
    )  # fmt: skip
    rest = list(argv)
    if folds is not None:
        matrix.check_folds(rest, folds)
    group = f"{kind}-{root.name}"
    cells = matrix.run_matrix(
        kind, rest, root, methods, seeds, launcher, group, folds, config.rescore_from, config.rerun,
        config.fold_subset,
    )  # fmt: skip
    subset = config.fold_subset
    ran = [c for c in cells if subset is None or c.fold in subset]
    failed = matrix.failed_cells(root, ran)
    if len(failed) == len(ran):
        for line in failed:
            console.print(line, highlight=False, soft_wrap=True)
        raise ConfigError(f"every cell of {root} failed (each cell's error.txt has the trace)")
    reference = defaults.reference
    drawn = None
    if kind == "ablation" and folds is None:
        path = matrix_report.write_summary(root, cells, reference, "ablation")
        drawn = path.with_suffix(".png")
    elif folds is not None:
        path = root / f"{kind}.md"
        verdicts = matrix_report.kfold_verdicts(root, cells, reference) if kind != "kfold" else ""
        path.write_text(matrix_report.kfold_markdown(root, cells) + verdicts)
    else:
        from safecast.reporting.compare_table import TIMINGS, compare_markdown
        from safecast.runs.compare import timings

        done = matrix_report.cells_by_method(root, cells)
        atomic_write_text(root / TIMINGS, json.dumps(timings(rest, root, done), indent=2))
        path = root / "compare.md"
        records = [r for by_seed in done.values() for r in by_seed.values()]
        path.write_text(compare_markdown(root, cells) + "\n" + matrix_report.code_note(records))
    from safecast.reporting.matrix_page import write_outputs
    from safecast.reporting.records import finished_cells

    written = write_outputs(
        root, kind, path.read_text(), finished_cells(root, cells), cells, reference, drawn
    )
    console.print(path.read_text())
    console.print(f"written: {', '.join(map(str, [path, *written]))} (and the cells under {root})")
    if failed:
        for line in failed:
            console.print(line, highlight=False, soft_wrap=True)
        console.print(f"[bold red]{len(failed)} of {len(ran)} cells failed[/bold red]: rerun "
                      "the command to retry them")  # fmt: skip
        raise SystemExit(1)
