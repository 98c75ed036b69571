"""Matrix cells and their records: the methods a matrix can run, each cell's identity and
folder, and the ``results.json`` it leaves — written by the runner (``safecast.runs.matrix``),
read by the reports."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from safecast.core.errors import ConfigError
from safecast.models.ablations import ABLATIONS


@dataclass(frozen=True)
class Method:
    """One row of a matrix: its label in tables and the config options that make it (option →
    value, as typed), or, for an ensemble, the base method and the number of its seeds
    averaged."""

    label: str
    options: Mapping[str, str] = field(default_factory=dict)
    ensemble: tuple[str, int] | None = None


CONFIG = "model.net.init_args.config."
"""Where a network's settings are (``model.net``'s ``config``)."""
CSLSTM = {"model.net.init_args.config": "null", "model.net": "safecast.models.cslstm.CSLSTM"}
"""The CS-LSTM baseline as ``model.net``, the shared configs' SafeCast settings dropped first
(both networks take a ``config``, which a change of class alone would keep)."""
METHODS: dict[str, Method] = {
    **{letter: Method(f"Method {letter}", {f"{CONFIG}ablation": letter}) for letter in ABLATIONS},
    **{
        f"{letter}_no_anchor": Method(
            f"Method {letter}, no CV anchor",
            {f"{CONFIG}ablation": letter, f"{CONFIG}cv_anchor": "false"},
        )
        for letter in ABLATIONS
    },
    "noRSS": Method("SafeCast (−RSS)", {f"{CONFIG}use_rss": "false"}),
    "guf_wide": Method("SafeCast (GUF σ from 0.3, not 0.1)", {f"{CONFIG}guf_sigma_init": "0.3"}),
    "fixed_rss": Method(
        "SafeCast (config's RSS accelerations, not estimated)", {"model.estimate_rss": "false"}
    ),
    "safecast": Method("SafeCast"),
    "small": Method("SafeCast (small)", {f"{CONFIG}variant": "small"}),
    "mean_anchor": Method("SafeCast (mean-velocity anchor)", {f"{CONFIG}anchor_velocity": "mean"}),
    "type_anchor": Method(
        "SafeCast (mean-velocity anchor for pedestrians)", {f"{CONFIG}anchor_velocity": "per_type"}
    ),
    "partial_targets": Method(
        "SafeCast (+ partial-window training targets)", {"data.init_args.train_targets": "partial"}
    ),
    "full_targets": Method(
        "SafeCast (full-window training targets only)", {"data.init_args.train_targets": "full"}
    ),
    "ensemble2": Method("SafeCast (ensemble of 2 seeds)", ensemble=("safecast", 2)),
    "ensemble3": Method("SafeCast (ensemble of 3 seeds)", ensemble=("safecast", 3)),
    "G_ensemble2": Method("Method G (ensemble of 2 seeds)", ensemble=("G", 2)),
    "zero_shot": Method(
        "SafeCast, init_checkpoint as is (no training)", {"trainer.max_epochs": "0"}
    ),
    "cslstm": Method("CS-LSTM", CSLSTM),
    "cslstm_cv": Method("CS-LSTM (CV anchor)", {**CSLSTM, f"{CONFIG}cv_anchor": "true"}),
}
"""Every method a matrix can run, by key (the ablation letters come from
``models.ablations.ABLATIONS``; ``<letter>_no_anchor`` is the same method decoding displacements
from the last position instead of from the constant-velocity forecast, to measure how much the
anchor shrinks each ablation)."""


@dataclass(frozen=True)
class Cell:
    """One (method, seed[, fold of a k-fold]) run of a matrix over fixed configs."""

    method: str
    seed: int
    fold: int | None = None
    folds: int | None = None

    @property
    def name(self) -> str:
        fold = "" if self.fold is None else f"-fold{self.fold}"
        return f"{self.method}-seed{self.seed}{fold}"

    def folder(self, root: Path) -> Path:
        folder = root / self.method / f"seed{self.seed}"
        return folder if self.fold is None else folder / f"fold{self.fold}"

    def members(self) -> list[Cell]:
        """The cells an ensemble method's cell averages (none for a trained method)."""
        ensemble = METHODS[self.method].ensemble
        if ensemble is None:
            return []
        base, size = ensemble
        return [Cell(base, self.seed * size + k, self.fold, self.folds) for k in range(size)]

    def options(self) -> list[str]:
        """The CLI options that make this cell out of the matrix's shared ones (an ensemble's:
        its base method's)."""
        method = METHODS[self.method]
        made_by = METHODS[method.ensemble[0]] if method.ensemble else method
        options = [f"--{key}={value}" for key, value in made_by.options.items()]
        options.append(f"--seed_everything={self.seed}")
        if self.fold is not None:
            options += [
                f"--data.init_args.folds={self.folds}",
                f"--data.init_args.fold={self.fold}",
            ]
        return options


def check_methods(methods: Sequence[str]) -> list[str]:
    """``methods`` (keys of :data:`METHODS`, e.g. ``A, D, G, noRSS``); an unknown key is a
    ``ConfigError`` listing the keys."""
    methods = list(methods)
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ConfigError(f"--methods: unknown {unknown}; choose from {list(METHODS)}")
    return methods


def read_record(path: Path) -> dict[str, Any]:
    """The JSON record at ``path``, or a ConfigError naming the file (and the line) when it is
    missing or not JSON."""
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"record {path} is missing") from None
    except json.JSONDecodeError as error:
        raise ConfigError(f"record {path}, line {error.lineno}: not JSON ({error.msg})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"record {path}: not UTF-8 text, so not JSON") from None


def record_field(
    record: Any, path: Path, *keys: str | int, kind: type = float, hint: str = ""
) -> Any:
    """``record[keys[0]][keys[1]]…`` (a str key into an object, an int into a list) as ``kind``
    (float takes an int too; no bool passes for a number), or a ConfigError naming the file and
    the field (``rows[0].sigma``), ``hint`` after it."""

    def label(upto: int) -> str:
        return "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in keys[:upto])[1:]

    value = record
    for depth, key in enumerate(keys):
        inside = isinstance(value, list) if isinstance(key, int) else isinstance(value, dict)
        if not inside or (key not in value if isinstance(key, str) else key >= len(value)):
            raise ConfigError(f"{path}: no field '{label(depth + 1)}'{hint}")
        value = value[key]
    accepted = (int, float) if kind is float else kind
    if not isinstance(value, accepted) or (kind in (int, float) and isinstance(value, bool)):
        raise ConfigError(
            f"{path}: field '{label(len(keys))}' is {value!r}; expected a {kind.__name__}{hint}"
        )
    return value


def commit_label(code: dict[str, Any]) -> str:
    """A record's ``code`` as a table names it: the commit, and whether the tree was dirty."""
    return (code.get("commit") or "?") + (" (uncommitted changes)" if code.get("dirty") else "")


def commits_of(records: Iterable[dict[str, Any]], missing: str = "?") -> str:
    """The commits of ``records`` (:func:`commit_label` of each one's ``code``), sorted and
    comma-separated; ``missing`` when there are none."""
    return ", ".join(sorted({commit_label(r.get("code") or {}) for r in records})) or missing


def run_note(source: str, facts: dict[str, Any]) -> str:
    """The line under a table of one command's record ``facts`` (``run.json``, ``data_gap.json``):
    the record folder ``source``, the command, the code and the wall time (``wall time`` as
    written, or ``wall_s`` in seconds)."""
    commit = commit_label(facts.get("code") or {})
    wall = facts.get("wall time") or f"{facts.get('wall_s', float('nan')):.0f} s"
    return f"Records: `{source}` (`{facts.get('command', '?')}`, code {commit}, {wall}).\n"


def cell_results(root: Path, cell: Cell) -> dict[str, Any] | None:
    """The cell's ``results.json`` (None if it never finished writing one)."""
    path = cell.folder(root) / "results.json"
    return read_record(path) if path.exists() else None


def finished_cells(root: Path, cells: Sequence[Cell]) -> list[tuple[Cell, dict[str, Any]]]:
    """The cells of ``cells`` whose record says they finished, each with its record."""
    return [(c, r) for c in cells if (r := cell_results(root, c)) and r.get("status") == "done"]


CELL_OPTIONS = frozenset({"seed_everything", "data.init_args.fold"})
"""Recorded options that tell a matrix's cells apart (with each method's own options)."""


def pooled_cells(
    matrices: Sequence[tuple[Path, Sequence[tuple[Cell, dict[str, Any]]]]],
) -> list[tuple[Cell, dict[str, Any]]]:
    """The finished cells of several matrices (each its root and :func:`finished_cells`)
    that continue one another with other seeds, as if they were one matrix (e.g. seed 0 in
    one root, seed 1 in another). Every cell's recorded options (``fingerprint``) must equal
    the first cell's but for :data:`CELL_OPTIONS` and the options that make the two cells'
    methods, and all must be of one fold count; a cell finished in two of them, a cell
    without recorded options, or a difference is a ConfigError naming the roots (and the
    options)."""
    from safecast.training.fingerprint import differences

    pooled: list[tuple[Cell, dict[str, Any]]] = []
    found: dict[Cell, Path] = {}
    first: tuple[Path, Cell, dict[str, Any]] | None = None
    for root, done in matrices:
        for cell, record in done:
            if cell in found:
                raise ConfigError(
                    f"cell {cell.name} finished in both {found[cell]} and {root}: pooled "
                    "matrices must hold other seeds of the same cells"
                )
            found[cell] = root
            options = (record.get("fingerprint") or {}).get("options") or {}
            if len(matrices) > 1 and not options:
                raise ConfigError(
                    f"cell {cell.name} of {root} records no options (fingerprint), so it cannot "
                    "be pooled with another matrix"
                )
            if first is None:
                first = (root, cell, options)
            base_root, base, base_options = first
            if cell.folds != base.folds:
                raise ConfigError(
                    f"cell {cell.name} of {root} is of a {cell.folds}-fold matrix, "
                    f"{base.name} of {base_root} of a {base.folds}-fold one: cannot pool them"
                )
            made = {
                name
                for m in (cell.method, base.method)
                for key in METHODS[m].options
                for name in recorded_names(key)
            }
            differ = differences(options, base_options, ignore=(*CELL_OPTIONS, *made))
            if differ:
                raise ConfigError(
                    f"cell {cell.name} of {root} differs from {base.name} of {base_root} by "
                    f"{differ}: pooled matrices may differ by their seeds only"
                )
            pooled.append((cell, record))
    return pooled


def recorded_names(option: str) -> set[str]:
    """``option`` and the names records of 0.4 hold it by (``model.model.ablation`` or
    ``model.cslstm.cv_anchor`` for ``model.net.init_args.config.…``, ``model.network`` for
    ``model.net``), so that committed records pool as they did."""
    if option == "model.net":
        return {option, "model.network"}
    if option.startswith(CONFIG):
        name = option.removeprefix(CONFIG)
        return {option, f"model.model.{name}", f"model.cslstm.{name}"}
    return {option}


def selected_checkpoint(root: Path, cell: Cell) -> str:
    """The checkpoint a finished cell of the matrix at ``root`` tested, as an absolute path
    (records hold it relative to the cell's folder)."""
    results = cell_results(root, cell)
    if results is None or results.get("status") != "done" or not results.get("best_checkpoint"):
        raise ConfigError(
            f"matrix {root}: cell {cell.name} has no finished results.json with a "
            f"best_checkpoint under {cell.folder(root)}"
        )
    return str((cell.folder(root) / results["best_checkpoint"]).resolve())


def matrix_cells(folder: Path) -> list[Cell]:
    """The cells of the matrix whose records are in ``folder``: those its latest command named
    (``matrix.json``: finished or pending) and every other cell that left a ``results.json``
    there (a root that several commands filled, e.g. other methods or seeds), in that order."""
    spec = read_record(folder / "matrix.json")
    folds = spec.get("folds")
    fold_ids: list[int | None] = list(range(folds)) if folds else [None]
    cells = [
        Cell(method, seed, fold, folds)
        for method in spec["methods"]
        for seed in spec["seeds"]
        for fold in fold_ids
    ]
    for path in sorted(folder.glob("*/seed*/**/results.json")):
        parts = path.relative_to(folder).parts
        fold = int(parts[2][4:]) if len(parts) == 4 and parts[2].startswith("fold") else None
        cell = Cell(parts[0], int(parts[1][4:]), fold, folds if fold is not None else None)
        if cell not in cells:
            cells.append(cell)
    return cells
