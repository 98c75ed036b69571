"""Experiment matrix: (dataset config, method, seed, budget) cells, resumable, in-process or
through submitit (SLURM, or its local executor on one machine).

Each cell runs in its own folder (``runs.matrix_cell``: its checkpoints, logs, report and
``results.json``). Re-running a matrix skips finished cells and resumes an interrupted cell from
its ``last.ckpt``. A failing cell records its error and does not stop the others; the next run
retries it. One matrix at a time holds the root (``runs.matrix_lock``).

An ensemble method (``Method.ensemble``) trains nothing itself: its cell of seed ``s`` tests the
selected checkpoints of its base method's cells of seeds ``k·s … k·s + k − 1`` (same fold;
disjoint groups, so the ensemble cells of different seeds are independent draws) as one
ensemble (``model.evaluation.ensemble_members``), with the base method's options; those member
cells are trained first when unfinished.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from safecast.core.errors import ConfigError
from safecast.core.io import atomic_write_text, check_checkpoint
from safecast.models.ablations import ABLATIONS
from safecast.reporting.records import Cell, cell_results, read_record
from safecast.runs.matrix_cell import cell_options, run_cell
from safecast.runs.matrix_lock import root_lock
from safecast.runs.matrix_options import MATRIX_OPTIONS
from safecast.training.cli import lightning_cli
from safecast.training.fingerprint import (
    BUDGET,
    code_version,
    differences,
    digest,
    resumable,
    stored_fingerprint,
)
from safecast.training.last_checkpoint import newest_last


@dataclass(frozen=True)
class MatrixKind:
    """Defaults of one matrix command: its methods, seeds and the reference of its Δ."""

    methods: tuple[str, ...]
    seeds: tuple[int, ...]
    reference: str


KINDS = {
    "ablation": MatrixKind((*ABLATIONS, "noRSS"), (0, 1, 2), "G"),
    "compare": MatrixKind(("safecast", "small", "cslstm", "cslstm_cv"), (0,), "safecast"),
    "kfold": MatrixKind(("safecast", "small"), (0,), "safecast"),
}


def check_folds(argv: Sequence[str], folds: int) -> None:
    """Before a k-fold trains anything: build fold 0's data (``data.folds``), which stops with a
    ``ConfigError`` when the data has fewer recordings (or vehicles) than folds."""
    options = [f"--data.init_args.folds={folds}", "--data.init_args.fold=0"]
    cli = lightning_cli(
        [*argv, *options, "--trainer.logger=false"], run=False, extra=MATRIX_OPTIONS
    )
    cli.datamodule.setup("fit")


def failed_cells(root: Path, cells: Sequence[Cell]) -> list[str]:
    """``"<cell>: <error>"`` per failed cell (a cell with no record counts as failed)."""
    lines = []
    for cell in cells:
        record = cell_results(root, cell) or {"status": "failed", "error": "no results.json"}
        if record.get("status") != "done":
            lines.append(f"- {cell.name}: {record.get('error')}")
    return lines


def check_cells(
    argv: Sequence[str], root: Path, cells: Sequence[Cell], rescore_from: str | None, rerun: bool
) -> None:
    """Before anything runs: every finished cell must carry the fingerprint of its options now,
    and every interrupted one a checkpoint it may resume under them; otherwise stop naming the
    cells and the options that changed, or with ``rerun`` delete those cells to run them again."""
    changed = []
    for cell in cells:
        options = cell_options(argv, root, cell, rescore_from)
        record = cell_results(root, cell) or {}
        last = newest_last([cell.folder(root) / "checkpoints"])
        if record.get("status") == "done":
            stored = record.get("fingerprint") or {"options": {}}
            if stored.get("digest") != digest(options):
                changed.append((cell, differences(options, stored["options"], limit=3)))
        elif last is not None:
            stored = stored_fingerprint(check_checkpoint(last, f"cell {cell.name}"))
            if stored is not None and not resumable(options, stored["options"]):
                diff = differences(options, stored["options"], limit=3, ignore=BUDGET)
                changed.append((cell, f"its last.ckpt: {diff}"))
    if not changed:
        return
    if rerun:
        for cell, _ in changed:
            shutil.rmtree(cell.folder(root))
        return
    listed = "; ".join(f"{cell.name} ({diff})" for cell, diff in changed[:4])
    more = f" and {len(changed) - 4} more" if len(changed) > 4 else ""
    raise ConfigError(
        f"matrix {root}: {len(changed)} cell(s) ran with other options: {listed}{more}; "
        "run them again with --rerun true, or give another --root"
    )


def is_done(root: Path, cell: Cell) -> bool:
    results = cell_results(root, cell)
    return results is not None and results.get("status") == "done"


@dataclass
class Launcher:
    """How pending cells run: ``inline`` (in this process, one after another) or ``submitit``
    (one job each; ``cluster`` "local" runs them on this machine through submitit's local
    executor, "slurm" or None lets submitit pick SLURM where it is available)."""

    kind: str = "inline"
    cluster: str | None = None
    timeout_min: int = 24 * 60
    slurm_partition: str | None = None
    gpus_per_node: int = 0
    cpus_per_task: int = 2

    def run(
        self, argv: Sequence[str], root: Path, cells: Sequence[Cell], group: str,
        rescore_from: str | None = None,
    ) -> None:  # fmt: skip
        if self.kind == "inline":
            for cell in cells:
                run_cell(argv, str(root), cell, group, rescore_from)
        elif self.kind == "submitit":
            self._submitit(argv, root, cells, group, rescore_from)
        else:
            raise ConfigError(f"--launcher {self.kind!r}: choose 'inline' or 'submitit'")

    def _submitit(
        self, argv: Sequence[str], root: Path, cells: Sequence[Cell], group: str,
        rescore_from: str | None,
    ) -> None:  # fmt: skip
        import submitit

        executor = submitit.AutoExecutor(folder=root / "submitit", cluster=self.cluster)
        params: dict[str, Any] = {"timeout_min": self.timeout_min, "name": group}
        if executor.cluster == "slurm":
            params.update(
                slurm_partition=self.slurm_partition, gpus_per_node=self.gpus_per_node,
                tasks_per_node=max(1, self.gpus_per_node), cpus_per_task=self.cpus_per_task,
            )  # fmt: skip
        executor.update_parameters(**{k: v for k, v in params.items() if v is not None})
        jobs = [
            executor.submit(run_cell, list(argv), str(root), cell, group, rescore_from)
            for cell in cells
        ]
        for job in jobs:
            job.result()


def recorded_kind(spec: dict[str, Any]) -> str:
    """The matrix command that wrote a ``matrix.json`` (``spec``); for one written before the
    kind was recorded, told from its methods and folds."""
    if "kind" in spec:
        return str(spec["kind"])
    if set(spec.get("methods") or ()) & set(KINDS["ablation"].methods):
        return "ablation"
    return "kfold" if spec.get("folds") else "compare"


def check_kind(root: Path, kind: str) -> None:
    """A matrix folder holds one kind of matrix: ``ConfigError`` when ``root``'s
    ``matrix.json`` was written by another command, is not a regular file (a folder, a broken
    link) or holds no JSON object (``read_record`` names the file and line)."""
    spec = root / "matrix.json"
    if not spec.exists() and not spec.is_symlink():
        return
    if not spec.is_file():
        raise ConfigError(
            f"--root {root}: {spec} is not a regular file; move it away or give another --root"
        )
    record = read_record(spec)
    if not isinstance(record, dict):
        raise ConfigError(f"record {spec}: expected a JSON object (a matrix's options)")
    if (theirs := recorded_kind(record)) != kind:
        raise ConfigError(
            f"--root {root} holds a {theirs} matrix ({spec}): give the {kind} matrix a folder "
            "of its own (another --root)"
        )


def run_matrix(
    kind: str,
    argv: Sequence[str],
    root: Path,
    methods: Sequence[str],
    seeds: Sequence[int],
    launcher: Launcher,
    group: str,
    folds: int | None = None,
    rescore_from: str | None = None,
    rerun: bool = False,
    fold_subset: Sequence[int] | None = None,
) -> list[Cell]:
    """Run every unfinished cell of the ``kind`` matrix (a key of :data:`KINDS`) of
    ``methods × seeds`` (× folds of a k-fold by recording),
    or re-test the cells of the matrix at ``rescore_from`` (``run_cell``); the ensemble cells
    run after every other cell, their members included; ``fold_subset`` runs only those folds
    (the matrix's other cells are listed, and left pending). Holds the root's lock; first checks
    every cell's fingerprint (:func:`check_cells`; ``rerun`` runs changed cells again). Returns
    the cells of ``methods × seeds`` (finished or not)."""
    fold_ids: list[int | None] = list(range(folds)) if folds else [None]
    if fold_subset is not None and not folds:
        raise ConfigError(
            f"--fold_subset {','.join(map(str, fold_subset))} picks folds of a k-fold: it needs "
            "--folds (e.g. --folds 5 --fold_subset 0,1)"
        )
    if fold_subset is not None and not set(fold_subset) <= set(range(folds)):
        raise ConfigError(
            f"--fold_subset {','.join(map(str, fold_subset))}: expected folds of 0…{folds - 1} "
            f"(--folds {folds})"
        )
    cells = [
        Cell(method, seed, fold, folds) for method in methods for seed in seeds for fold in fold_ids
    ]
    runnable = [c for c in cells if fold_subset is None or c.fold in fold_subset]
    ensembles = [cell for cell in runnable if cell.members()]
    trained = [cell for cell in runnable if cell not in ensembles]
    members = dict.fromkeys(member for cell in ensembles for member in cell.members())
    trained += [member for member in members if member not in trained]
    with root_lock(root):
        check_kind(root, kind)
        check_cells(argv, root, [*trained, *ensembles], rescore_from, rerun)
        options = {"kind": kind, "argv": list(argv), "methods": list(methods), "seeds": list(seeds)}
        options.update(folds=folds, rescore_from=rescore_from, code=code_version())
        atomic_write_text(root / "matrix.json", json.dumps(options, indent=2))
        for stage in (trained, ensembles):
            pending = [cell for cell in stage if not is_done(root, cell)]
            launcher.run(argv, root, pending, group, rescore_from)
    return cells
