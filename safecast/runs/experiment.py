"""The main job behind ``safecast run``: fit, test the best checkpoint, results, report (the
matrices are ``runs.matrix_command``)."""

from __future__ import annotations

import json
import os
import shlex
import time
from pathlib import Path
from typing import Any

from lightning.pytorch.cli import LightningCLI

from safecast.core.console import console
from safecast.core.io import atomic_write_text, check_checkpoint
from safecast.reporting import render
from safecast.reporting.headline import headline, headline_title
from safecast.reporting.tables import write_results
from safecast.training.cli import SafeCastCLI, lightning_cli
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
