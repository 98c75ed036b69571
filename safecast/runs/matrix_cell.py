"""One matrix cell: its options, its loggers' labels and its run (``runs.fit_test``, the path
``safecast run`` takes), recorded in its folder's ``results.json``.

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

from safecast.core.io import atomic_write_text
from safecast.reporting.records import Cell, cell_results, selected_checkpoint
from safecast.runs.fit_test import Rescore, fit_test_record
from safecast.runs.matrix_options import MATRIX_OPTIONS
from safecast.training.cli import lightning_cli, parsed_options
from safecast.training.fingerprint import code_version, digest, machine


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
        rescore = None
        if members:
            rescore = Rescore(members[0], None)  # an ensemble: no one σ
            argv = [*argv, f"--model.evaluation.ensemble_members={json.dumps(members[1:])}"]
        elif rescore_from is not None:
            rescore = Rescore(selected_checkpoint(source_root, cell), cell.folder(source_root))
        record = {"status": "done", **_test_cell(list(argv), folder, cell, group, rescore)}
        if members:
            record["ensemble_members"] = members
        if rescore is not None:  # tested what another cell trained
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


def _test_cell(
    argv: list[str], folder: Path, cell: Cell, group: str, rescore: Rescore | None
) -> dict[str, Any]:
    """The cell's run in ``folder`` (its loggers relabelled, its checkpoints in
    ``folder/checkpoints``): fit, resuming its ``last.ckpt``, and test, or test ``rescore``'s
    checkpoint; what its ``results.json`` records of it."""
    labels = RunLabels(str(folder), group, cell.name, (cell.method, f"seed{cell.seed}"))
    cli = lightning_cli(
        [*argv, *cell.options(), f"--trainer.default_root_dir={folder}"], run=False,
        labels=labels, extra=MATRIX_OPTIONS,
    )  # fmt: skip
    for callback in cli.trainer.checkpoint_callbacks:
        if isinstance(callback, ModelCheckpoint):
            callback.dirpath = str(folder / "checkpoints")
    lead = {"matrix": group, "cell": cell.name}
    tested = fit_test_record(cli, f"{group}: {cell.name}", lead, resume="last", rescore=rescore)
    trained = {"epochs": tested.epochs} if rescore is None else {"rescored": True}
    if tested.guf:
        trained["guf"] = tested.guf
    scoring = cli.model.rss.params.to_dict()  # the run's RSS limits, which scored its safety
    return {"best_checkpoint": tested.checkpoint, **trained, **tested.results,
            "scoring_rss": scoring}  # fmt: skip
