"""One run's path, shared by ``safecast run`` (``runs.experiment``; ``make run`` and its
fine-tuning run it) and every matrix cell (``runs.matrix_cell``): fit, or resume, and test the
checkpoint selected, or test a checkpoint another run trained; then record the run in its
``report.html`` and say what it was."""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lightning.pytorch.loggers import CSVLogger, WandbLogger

from safecast.reporting.figures import run_csv_logs, write_figures
from safecast.reporting.html import write_report_page
from safecast.runs.guf import guf_record
from safecast.training.cli import SafeCastCLI
from safecast.training.fingerprint import code_version, machine
from safecast.training.last_checkpoint import newest_last
from safecast.training.module import test_results
from safecast.training.options import verbose

Results = dict[str, dict[str, float]]
"""Test results per row: ``{"model": …, "constant_velocity": …, …}`` (``test_results``)."""


@dataclass(frozen=True)
class Rescore:
    """A checkpoint another run trained, tested instead of fitting, and the run folder whose
    CSV logs hold its GUF σ history (``trained_in``; None for an ensemble: no one σ)."""

    checkpoint: str
    trained_in: Path | None


@dataclass(frozen=True)
class Tested:
    """What :func:`fit_test_record` left: the test ``results``, the ``checkpoint`` tested
    (None: the weights in memory, of a fit that saved none), the ``epochs`` trained (None when
    re-scored), what the tested network's GUF noise learned (``guf``; empty without GUF), the
    run's ``facts`` and its ``report``."""

    results: Results
    checkpoint: str | None
    epochs: int | None
    guf: dict[str, Any]
    facts: dict[str, Any]
    report: Path


def fit_test_record(
    cli: SafeCastCLI, title: str, lead: Mapping[str, Any], resume: str | None = None,
    rescore: Rescore | None = None, figures: bool = False,
) -> Tested:  # fmt: skip
    """The run ``cli`` configures, in its ``trainer.default_root_dir``.

    An empty test split stops it before it trains. Then it fits (resuming ``resume``: a file
    or ``last``; guarded by ``SafeCastCLI.prepare_fit``) and tests the best checkpoint by the
    ``ModelCheckpoint``'s monitor, else the newest ``last*.ckpt`` (a run that validated
    nothing), else the weights in memory; with ``rescore`` it trains nothing and tests that
    checkpoint (``SafeCastCLI.check_scored`` guards it). Every wandb run is finished, on an
    error too. ``report.html`` (``title``) leads with ``lead`` and the run's facts, then the
    results beside constant velocity, the learning curves and, with ``figures``, the tested
    network's figures (``figures/``)."""
    cli.datamodule.setup("test")
    start = time.perf_counter()
    results, checkpoint = _fit_and_test(cli, resume, rescore)
    trainer = cli.trainer
    data = cli.datamodule
    evaluation = cli.model.evaluation
    facts = {
        **lead,
        "data": f"{type(data).__name__}: " + ", ".join(map(str, getattr(data, "paths", []) or [])),
        "samples": ", ".join(f"{name} {len(ds)}" for name, ds in data.datasets.items()),
        "seed": cli.config.get("seed_everything"),
        "budget": f"max_epochs {trainer.max_epochs}, {trainer.global_step} steps",
        "point forecast": evaluation.point_forecast
        + (", test-time mirror" if evaluation.test_time_mirror else ""),
        "tested checkpoint": checkpoint,
        "code": code_version(),
        "wall time": f"{time.perf_counter() - start:.0f} s",
        "machine": machine(),
    }
    root = Path(trainer.default_root_dir)
    history = root if rescore is None else rescore.trained_in
    guf = guf_record(cli.model.net, run_csv_logs(history)) if history is not None else {}
    report = _write_report(cli, root, title, results, facts, figures)
    epochs = trainer.current_epoch if rescore is None else None
    return Tested(results, checkpoint, epochs, guf, facts, report)


def _fit_and_test(
    cli: SafeCastCLI, resume: str | None, rescore: Rescore | None
) -> tuple[Results, str | None]:
    """Fit and test (or test ``rescore``'s checkpoint): the results and the checkpoint tested."""
    trainer = cli.trainer
    try:
        if rescore is None:
            trainer.fit(cli.model, datamodule=cli.datamodule, ckpt_path=cli.prepare_fit(resume))
            selected = trainer.checkpoint_callback
            last = newest_last(cli.checkpoint_folders())
            checkpoint = (selected.best_model_path if selected else None) or (
                str(last) if last else None
            )
        else:
            checkpoint = rescore.checkpoint
            cli.check_scored(checkpoint)
        logged = trainer.test(
            cli.model, datamodule=cli.datamodule, ckpt_path=checkpoint, verbose=verbose()
        )[0]
    finally:
        for logger in trainer.loggers:
            if isinstance(logger, WandbLogger):
                logger.experiment.finish()
    return test_results(logged), checkpoint


def _write_report(
    cli: SafeCastCLI, root: Path, title: str, results: Results, facts: Mapping[str, Any],
    figures: bool,
) -> Path:  # fmt: skip
    """``<root>/report.html``: ``facts``, ``results``, the learning curves of the run's CSV log,
    and with ``figures`` those of the tested network (the two largest-error test scenes, GUF
    noise and its σ over the run's epochs, RMSE vs horizon), and its resolved configuration."""
    drawn: list[Path] = []
    if figures:
        module = cli.model.cpu().eval()
        test, dt = cli.datamodule.datasets["test"], module.net.config.dt
        rows, drawn = write_figures(module, test, dt, root / "figures", run=root)
        facts = {**facts, "figures": f"test scenes {rows} (largest ADE)"}
    csv_log = next((Path(lg.log_dir) / "metrics.csv" for lg in cli.trainer.loggers
                    if isinstance(lg, CSVLogger)), None)  # fmt: skip
    config = cli.parser.dump(cli.config, skip_none=False)
    return write_report_page(root / "report.html", title, results, facts, config, csv_log, drawn)
