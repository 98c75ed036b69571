"""One matrix cell: its options, its loggers' labels and its run, recorded in its folder's
``results.json``.

A cell's folder ``<root>/<method>/seed<k>/`` (``/fold<f>`` in a k-fold) holds its checkpoints,
the logs of the configured loggers (each with its own options but the cell folder as its
``save_dir``; wandb: ``group`` = the matrix name, ``name`` = ``<method>-seed<k>``, the method and
seed added to its tags), its ``report.html`` and, when it has finished, ``results.json``: the
test metrics of the checkpoint it tested, SafeCast and constant velocity on the same batches,
and what its GUF noise learned (``runs.guf.guf_record``; a re-scored cell records its tested
network's σ with the history in the CSV logs of the cell that trained it, an ensemble none).
An interrupted cell resumes from its ``last.ckpt`` (``--ckpt_path last``) — bit-identical to an
uninterrupted run (see ``SafeCastModule``). A failing cell writes its error to
``results.json`` and ``error.txt``.
"""

from __future__ import annotations

import json
import os
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from jsonargparse import Namespace
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import CSVLogger, WandbLogger

from safecast.core.io import atomic_write_text
from safecast.reporting.figures import run_csv_logs
from safecast.reporting.html import write_report_page
from safecast.reporting.records import Cell, cell_results, selected_checkpoint
from safecast.runs.guf import guf_record
from safecast.runs.matrix_options import MATRIX_OPTIONS
from safecast.training.cli import lightning_cli, parsed_options
from safecast.training.fingerprint import code_version, digest, machine
from safecast.training.module import test_results
from safecast.training.options import verbose


@dataclass(frozen=True)
class RunLabels:
    """What a matrix sets on every configured logger of one of its cells, keeping the logger's
    other options: the folder, and for wandb the run's group, name and added tags (the
    ``labels`` of ``training.cli.lightning_cli``)."""

    save_dir: str
    group: str
    name: str
    tags: tuple[str, ...] = ()

    def __call__(self, trainer: Namespace) -> None:
        """Set these labels on the logger specs of a parsed ``trainer`` section."""
        loggers = trainer.get("logger")
        specs = loggers if isinstance(loggers, list) else [loggers]
        for spec in specs:
            if not isinstance(spec, Namespace) or "init_args" not in spec:
                continue
            args = spec.init_args
            if "save_dir" in args:
                args.save_dir = self.save_dir
            if str(spec.class_path).endswith("WandbLogger"):
                args.group, args.name = self.group, self.name
                args.tags = [*(args.get("tags") or []), *self.tags]


def cell_options(
    argv: Sequence[str], root: Path, cell: Cell, rescore_from: str | None = None
) -> dict[str, Any]:
    """The fingerprinted options of the cell (``safecast.training.fingerprint``): its resolved
    config, and what it tests when it trains nothing (the re-scored matrix, as a path relative to
    ``root`` so that it reads alike in every clone; the ensemble's members)."""
    folder = cell.folder(root)
    options = parsed_options(
        [*argv, *cell.options(), f"--trainer.default_root_dir={folder}"], MATRIX_OPTIONS
    )
    if rescore_from is not None:
        options["matrix.rescore_from"] = os.path.relpath(
            Path(rescore_from).resolve(), root.resolve()
        )
    if cell.members():
        options["matrix.ensemble_members"] = [member.name for member in cell.members()]
    return options


def run_cell(
    argv: Sequence[str], root: str, cell: Cell, group: str, rescore_from: str | None = None
) -> dict[str, Any]:
    """Fit (or resume) and test one cell; returns and writes its ``results.json``.

    ``argv``: the LightningCLI options shared by every cell (``--config`` files, overrides).
    ``rescore_from``: another matrix folder; instead of fitting, the same cell's selected
    checkpoint there is tested with ``argv`` (e.g. another evaluation option). An ensemble
    cell tests its members' selected checkpoints (in ``rescore_from`` when given, else in
    ``root``) together. Errors are caught, recorded and returned as
    ``{"status": "failed", ...}``.
    """
    folder = cell.folder(Path(root))
    folder.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    options = cell_options(argv, Path(root), cell, rescore_from)
    try:
        source_root = Path(root if rescore_from is None else rescore_from)
        members = [selected_checkpoint(source_root, member) for member in cell.members()]
        trained_in = None if members else cell.folder(source_root)  # an ensemble: no one σ
        if members:
            source: str | None = members[0]
            argv = [*argv, f"--model.evaluation.ensemble_members={json.dumps(members[1:])}"]
        else:
            source = None if rescore_from is None else selected_checkpoint(source_root, cell)
        results = _fit_and_test_cell(list(argv), folder, cell, group, source, trained_in)
        record = {"status": "done", **results}
        if members:
            record["ensemble_members"] = members
        if source is not None:  # tested what another cell trained
            record.update(_trained_epochs(source_root, cell.members() or [cell]))
    except Exception as error:
        (folder / "error.txt").write_text(traceback.format_exc())
        record = {"status": "failed", "error": f"{type(error).__name__}: {error}"}
    record.update(
        method=cell.method, seed=cell.seed, fold=cell.fold, wall_s=time.perf_counter() - started,
        fingerprint={"digest": digest(options), "options": options}, code=code_version(),
        machine=machine(),
    )  # fmt: skip
    if record.get("best_checkpoint"):
        record["best_checkpoint"] = os.path.relpath(record["best_checkpoint"], folder)
    atomic_write_text(folder / "results.json", json.dumps(record, indent=2, sort_keys=True))
    return record


def _trained_epochs(root: Path, cells: Sequence[Cell]) -> dict[str, int]:
    """``{"epochs": n}`` when the records of ``cells`` in ``root`` (whose checkpoints a cell
    tests) all trained ``n`` epochs; nothing when they differ or have none."""
    epochs = {(cell_results(root, cell) or {}).get("epochs") for cell in cells}
    return {"epochs": epochs.pop()} if len(epochs) == 1 and None not in epochs else {}


def _fit_and_test_cell(
    argv: list[str], folder: Path, cell: Cell, group: str, checkpoint: str | None = None,
    trained_in: Path | None = None,
) -> dict[str, Any]:  # fmt: skip
    """Fit (resuming ``last.ckpt``) and test the best checkpoint; with ``checkpoint``, only
    test that one. ``trained_in``: the cell folder whose CSV logs hold the tested network's σ
    history (its GUF record); None records none."""
    labels = RunLabels(str(folder), group, cell.name, (cell.method, f"seed{cell.seed}"))
    cli = lightning_cli(
        [*argv, *cell.options(), f"--trainer.default_root_dir={folder}"], run=False,
        labels=labels, extra=MATRIX_OPTIONS,
    )  # fmt: skip
    trainer = cli.trainer
    for callback in trainer.checkpoint_callbacks:
        if isinstance(callback, ModelCheckpoint):
            callback.dirpath = str(folder / "checkpoints")
    last = folder / "checkpoints" / "last.ckpt"
    try:
        if checkpoint is None:
            resume = cli.prepare_fit(str(last) if last.exists() else None)
            trainer.fit(cli.model, datamodule=cli.datamodule, ckpt_path=resume)
            best = trainer.checkpoint_callback.best_model_path or (
                str(last) if last.exists() else None
            )
        else:
            best = checkpoint
            cli.check_scored(checkpoint)
        metrics = trainer.test(
            cli.model, datamodule=cli.datamodule, ckpt_path=best, verbose=verbose()
        )[0]
    finally:
        for logger in trainer.loggers:
            if isinstance(logger, WandbLogger):
                logger.experiment.finish()
    results = test_results(metrics)
    csv_log = next((Path(lg.log_dir) / "metrics.csv" for lg in trainer.loggers
                    if isinstance(lg, CSVLogger)), None)  # fmt: skip
    facts = {
        "matrix": group, "cell": cell.name, "tested checkpoint": str(best),
        "budget": f"max_epochs {trainer.max_epochs}, {trainer.global_step} steps",
        "code": code_version(),
    }  # fmt: skip
    write_report_page(
        folder / "report.html", f"{group}: {cell.name}", results, facts,
        " ".join([*argv, *cell.options()]), csv_log,
    )  # fmt: skip
    trained = {"epochs": trainer.current_epoch} if checkpoint is None else {"rescored": True}
    if trained_in is not None and (guf := guf_record(cli.model.net, run_csv_logs(trained_in))):
        trained["guf"] = guf
    scoring = cli.model.scoring_rss.to_dict() if cli.model.scoring_rss is not None else None
    return {"best_checkpoint": best, **trained, **results, "scoring_rss": scoring}
