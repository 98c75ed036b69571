"""``safecast run``, the main job (``make run`` runs it, its fine-tuning too): fit, test the
checkpoint selected (``runs.fit_test``), then its results, ``run.json``, ``best.ckpt`` and
``report.html``."""

from __future__ import annotations

import json
import os
import shlex
from pathlib import Path

from safecast.core.console import console
from safecast.core.io import atomic_write_text
from safecast.reporting import render
from safecast.reporting.headline import headline, headline_title
from safecast.reporting.tables import write_results
from safecast.runs.fit_test import fit_test_record
from safecast.training.cli import lightning_cli


def link_best(best: Path, link: Path) -> None:
    """Point ``link`` (``<default_root_dir>/best.ckpt``) at the checkpoint ``run`` tested, so
    later commands (``make sim2real``, fine-tuning) need not guess among ``best-*.ckpt``."""
    if link.is_symlink() or link.exists():
        link.unlink()
    link.symlink_to(os.path.relpath(best.resolve(), link.parent.resolve()))


def run_experiment(argv: list[str]) -> None:
    """The main job: fit (``--ckpt_path last`` resumes an interrupted one), test the best
    checkpoint beside constant velocity, print the table, write ``results.{json,md}``,
    ``run.json`` (what the run was, its resolved options and what its GUF noise learned),
    ``best.ckpt`` and ``report.html`` with the tested network's figures."""
    cli = lightning_cli(argv, run=False, prog="safecast run")
    root = Path(cli.trainer.default_root_dir)
    lead = {"command": shlex.join(["safecast", "run", *argv])}
    tested = fit_test_record(
        cli, f"SafeCast run: {root}", lead, resume=cli.config.get("ckpt_path"), figures=True
    )
    as_json, as_md = write_results(tested.results, root, cli.model.evaluation.point_forecast)
    record = {**tested.facts, "options": cli.options}  # the resolved, fingerprinted config
    if tested.guf:
        record["guf"] = tested.guf
    atomic_write_text(root / "run.json", json.dumps(record, indent=2, default=str))
    if tested.checkpoint:
        link_best(Path(tested.checkpoint), root / "best.ckpt")
    console.print(f"report: {tested.report}")
    results = tested.results
    console.print(render.console(headline(results), f"{headline_title(results)}, test split"))
    console.print(f"results: {as_md} and {as_json}")
    checkpoint = cli.trainer.checkpoint_callback
    where = checkpoint.dirpath if checkpoint else None
    console.print(f"checkpoints: {where} (tested: {tested.checkpoint})")
    for logger in cli.trainer.loggers:
        console.print(f"dashboard ({type(logger).__name__}): {logger.save_dir}")
