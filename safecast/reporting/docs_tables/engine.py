"""The results tables of the README and ``docs/``, regenerated from committed records.

A table in a Markdown file sits between two markers naming how it is made and from which
record folder (relative to the repository root)::

    <!-- table kfold docs/results/sim2real_group reference=safecast -->
    ... generated ...
    <!-- /table -->

Each kind is a function of :data:`TABLES` from the repository root, the marker's source and its
options to the table's Markdown, which ends with a line naming its records and the code commits
they come from; docs/design.md ("Results records") says what each kind shows. A record folder
holds what a matrix, run, test run or tool wrote, without checkpoints (:func:`copy_records`).
``safecast tables`` rewrites every table; ``--check`` only lists the tables that differ from
their records (the test suite fails on any). A table of numbers outside the markers (an older
log whose run kept no records) must say so on the line above it with a ``<!-- hand-copied: why
-->`` comment; ``safecast tables`` counts them, and an undeclared one fails ``--check``
(:func:`undeclared_tables`)."""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from safecast.core.errors import ConfigError
from safecast.reporting import data_gap
from safecast.reporting import render as render_table
from safecast.reporting.compare_table import TIMINGS, compare_markdown
from safecast.reporting.docs_tables import suite_runs
from safecast.reporting.docs_tables.claims import claims_markdown, folds_markdown, paper_markdown
from safecast.reporting.docs_tables.paper_vs_here import headline_table, paper_vs_here
from safecast.reporting.docs_tables.variants import variant_markdown
from safecast.reporting.frame import cells_frame, values_by
from safecast.reporting.headline import metric_table, rmse_columns, safety
from safecast.reporting.matrix_tables import (
    kfold_markdown,
    kfold_verdicts,
    primary_metric,
)
from safecast.reporting.records import (
    Cell,
    commits_of,
    finished_cells,
    matrix_cells,
    pooled_cells,
    read_record,
    record_field,
    run_note,
)
from safecast.reporting.render import fixed
from safecast.reporting.tables import gradient_markdown, guf_markdown, parameters_markdown

MARKER = re.compile(
    r"<!-- table (?P<kind>[a-z-]+) (?P<source>\S+)(?P<options>(?: [a-z_]+=\S+)*) -->\n"
    r"(?P<body>.*?)<!-- /table -->",
    re.S,
)
HAND_COPIED = "<!-- hand-copied:"
"""The comment above a table of numbers whose run left no record (an older log), saying so."""
NUMBER = re.compile(r"\d\.\d|\d ?%")
"""What makes a table one of results: a decimal or a percentage in it."""
GRADIENTS = "guf_gradient_*.json"
"""The records of ``safecast guf-gradient --record`` (one per objective)."""


def documents(repo: Path) -> list[Path]:
    """The README, every Markdown file under ``docs/`` and the benchmarks' history."""
    docs = sorted((repo / "docs").rglob("*.md"))
    return [repo / "README.md", *docs, repo / "benchmarks" / "history.md"]


Options = dict[str, str]
Table = Callable[[Path, str, Options], str]
"""A table kind: from the repository root, the marker's source and options to its Markdown."""


def _folder(repo: Path, kind: str, source: str) -> Path:
    """The record folder ``repo/source`` of a table ``kind`` (a ConfigError when absent)."""
    folder = repo / source
    if not folder.is_dir():
        raise ConfigError(f"table {kind} {source}: no record folder {folder}")
    return folder


def _pytest_table(repo: Path, source: str, options: Options) -> str:
    slowest = options.get("slowest", "0")
    if not slowest.isdigit():
        raise ConfigError(f"table pytest {source}: slowest={slowest} is not a count of tests")
    return suite_runs.pytest_markdown(repo, source, int(slowest))


def _claims_table(repo: Path, source: str, options: Options) -> str:
    spec = read_record(repo / source)
    names = options.get("records", spec["records"])
    matrices, note = _matrices(repo, f"table claims {source}", names)
    brief = options.get("brief", "false")
    if brief not in ("true", "false"):
        raise ConfigError(f"table claims {source}: brief={brief}, expected true or false")
    done = pooled_cells([(root, finished) for root, _, finished in matrices])
    return claims_markdown(spec, done, brief == "true") + note


def _run_table(repo: Path, source: str, options: Options) -> str:
    folder = _folder(repo, "run", source)
    stored = read_record(folder / "results.json")
    rows = ("model", "constant_velocity", "mean_velocity")
    results = {k: stored[k] for k in (*rows, *sorted(set(stored) - set(rows))) if k in stored}
    facts = read_record(folder / "run.json")
    rmse = metric_table(results, rmse_columns(results["model"]))
    return (
        render_table.markdown(rmse, fixed(2)) + "\nSafety and calibration (%):\n\n"
        + render_table.markdown(safety(results), fixed(1)) + "\n" + run_note(source, facts)
    )  # fmt: skip


def _matrix_table(kind: str, summary: Callable[[Path, list[Cell], Options], str]) -> Table:
    """A table of one matrix's records: ``summary`` of its cells, then the line naming them."""

    def table(repo: Path, source: str, options: Options) -> str:
        [(folder, cells, _)], note = _matrices(repo, f"table {kind} {source}", source)
        return summary(folder, cells, options) + note

    return table


def _kfold(folder: Path, cells: list[Cell], options: Options) -> str:
    text = kfold_markdown(folder, cells)
    if "reference" in options:
        text += kfold_verdicts(folder, cells, options["reference"])
    return text


TABLES: dict[str, Table] = {
    "kfold": _matrix_table("kfold", _kfold),
    "folds": _matrix_table(
        "folds", lambda folder, cells, o: folds_markdown(folder, cells, o.get("reference", "G"))
    ),
    "claims": _claims_table,
    "paper": lambda repo, source, o: paper_markdown(read_record(repo / source)),
    "guf": lambda repo, source, o: guf_table(
        _folder(repo, "guf", source), source, o.get("method", "G")
    ),
    "run": _run_table,
    "headline": lambda repo, source, o: render_table.markdown(
        headline_table(repo, source), str, right=["SafeCast", "constant velocity"]
    ),
    "budget": lambda repo, source, o: budget(repo, source),
    "params": lambda repo, source, o: parameters_markdown(
        read_record(repo / source)["parameters_k"]
    ),
    "variant": lambda repo, source, o: variant(
        repo, source, o.get("reference", "G"), o.get("suffix", "")
    ),
    "pytest": _pytest_table,
    "compare": _matrix_table("compare", lambda folder, cells, o: compare_markdown(folder, cells)),
    "guf-gradient": lambda repo, source, o: gradient_table(
        _folder(repo, "guf-gradient", source), source
    ),
    "paper-vs-here": lambda repo, source, o: render_table.markdown(
        paper_vs_here(repo, source), str
    ),
    "data-gap": lambda repo, source, o: data_gap.gap_table(
        _folder(repo, "data-gap", source), source
    ),
    "data-gap-steps": lambda repo, source, o: data_gap.steps_table(
        {s: _folder(repo, "data-gap-steps", s) for s in source.split(",")}
    ),
}
"""Every table kind by name (the module docstring says what each is)."""


def render(repo: Path, kind: str, source: str, options: Options) -> str:
    """The Markdown of the table ``kind`` made from the records at ``repo/source``."""
    if kind not in TABLES:
        raise ConfigError(f"table kind {kind!r} ({source}): expected one of {list(TABLES)}")
    return TABLES[kind](repo, source, options)


def guf_table(folder: Path, source: str, method: str) -> str:
    """The learned GUF σ of a run (its ``run.json``) or of ``method``'s finished cells of a
    matrix, one column per fold (seeds averaged) or per seed."""
    if not (folder / "matrix.json").is_file():
        facts = read_record(folder / "run.json")
        if not facts.get("guf"):
            raise ConfigError(f"table guf {source}: the run recorded no GUF noise")
        return guf_markdown({"tested": [facts["guf"]]}) + "\n" + run_note(source, facts)
    cells = [c for c in matrix_cells(folder) if c.method == method]
    noisy = [(c, r) for c, r in finished_cells(folder, cells) if r.get("guf")]
    if not noisy:
        raise ConfigError(
            f"table guf {source}: no finished cell of method {method} recorded its GUF noise"
        )
    columns: dict[str, list[dict[str, Any]]] = {}
    for cell, record in noisy:
        label = f"fold {cell.fold}" if cell.fold is not None else f"seed {cell.seed}"
        columns.setdefault(label, []).append(record["guf"])
    return guf_markdown(columns) + "\n" + _records_note(source, [r for _, r in noisy], len(cells))


GRADIENT_FIELDS = {"objective": str, "batches": int, "checkpoint": str, "command": str}
GRADIENT_ROW = {"block": str, "feature": str, "sigma": float, "mean": float, "sem": float}


def _gradient_record(path: Path) -> dict[str, Any]:
    """One ``guf_gradient_<objective>.json``, checked field by field (a ConfigError naming the
    file and the field)."""
    record = read_record(path)
    rows = record_field(record, path, "rows", kind=list)
    if not rows:
        raise ConfigError(f"record {path}: no rows")
    for name, kind in GRADIENT_FIELDS.items():
        record_field(record, path, name, kind=kind)
    for k in range(len(rows)):
        for name, kind in GRADIENT_ROW.items():
            record_field(record, path, "rows", k, name, kind=kind)
    return record


def gradient_table(folder: Path, source: str) -> str:
    """The GUF gradients of ``safecast guf-gradient --record`` in ``folder``, the NLL's first,
    and a line naming their commands, code and machines."""
    paths = sorted(folder.glob(GRADIENTS))
    if not paths:
        raise ConfigError(f"table guf-gradient {source}: no {GRADIENTS} in {folder}")
    records = [_gradient_record(p) for p in paths]
    objectives = [r["objective"] for r in records]
    if len(set(objectives)) < len(objectives):
        raise ConfigError(f"table guf-gradient {source}: objectives {objectives} repeat")
    records.sort(key=lambda r: r["objective"] != "NLL")
    try:
        table = gradient_markdown(records)
    except ValueError as error:
        raise ConfigError(f"table guf-gradient {source}: {error}") from None
    machines = ", ".join(sorted({str((r.get("machine") or {}).get("cpu")) for r in records}))
    commands = "; ".join(f"`{r['command']}`" for r in records)
    return (
        table + f"\nRecords: `{source}` ({commands}; code {commits_of(records)} on {machines}).\n"
    )


def budget(repo: Path, source: str) -> str:
    """The same cells at several budgets: ``source`` names record folders (comma-separated), one
    matrix each (e.g. one ablation at 10 and at 30 epochs). For every method and fold finished in
    all of them, the primary metric (WSADE, or RMSE AVG) at each budget (seeds averaged) and its
    change from the first to the last; then each budget's methods ranked by their mean over the
    folds that every one of them finished — the ranking a longer budget would have to keep. Two
    folders at the same budget (e.g. the same cells rerun on newer code) are told apart by the
    commits of their common cells (and by their folders when the commits are the same too); a
    change is "none: every test metric identical" where the cells' records agree to the bit."""
    folders = source.split(",")
    matrices, note = _matrices(repo, f"table budget {source}", source)
    frames = [cells_frame(done).query("row == 'model'") for _, _, done in matrices]
    keys = {primary_metric(set(f.metric)) if not f.empty else "rmse_avg" for f in frames}
    if len(keys) > 1:
        raise ConfigError(f"table budget {source}: the record folders score different metrics")
    key = keys.pop()
    # (method, fold) rows in the first folder's order, one column per folder: the common cells
    values = pd.concat([values_by(f, key).stack() for f in frames], axis=1, join="inner")
    values = values.dropna()
    if values.empty:
        return f"No method and fold is finished at every budget yet ({source}).\n"
    labels = []
    for name, (_, _, done) in zip(folders, matrices, strict=True):
        epochs = sorted({int(r["epochs"]) for _, r in done if "epochs" in r})
        labels.append("/".join(map(str, epochs)) + " epochs" if epochs else name)
    if len(set(labels)) < len(labels):  # the same budget: tell the folders by their code
        for k, (_, _, done) in enumerate(matrices):
            common = [r for c, r in done if (c.method, c.fold or 0) in values.index]
            codes = {(r.get("code") or {}).get("commit") or "?" for r in common}
            labels[k] += ", code " + ", ".join(sorted(codes))
    if len(set(labels)) < len(labels):  # the same code too: tell them by their folder
        labels = [f"{label} ({name})" for label, name in zip(labels, folders, strict=True)]
    metric = "WSADE" if key == "wsade" else "AVG"
    table = values.map("{:.3f}".format).set_axis([f"{metric}, {x}" for x in labels], axis=1)
    table["change"] = [
        f"{c:+.1%}".replace("%", " %") for c in values.iloc[:, -1] / values.iloc[:, 0] - 1
    ]
    same = [all(_same_tests(f, frames[0], *cell) for f in frames[1:]) for cell in values.index]
    table.loc[same, "change"] = "none: every test metric identical"
    table = table.reset_index("fold")
    table.index = pd.Index([f"Method {m}" for m in table.index], name="Method")
    grid = values.iloc[:, 0].unstack()  # methods × folds, NaN where a cell is not common
    folds = sorted(grid.columns[grid.notna().all()]) or sorted(grid.columns)
    methods = list(dict.fromkeys(values.index.get_level_values("method")))
    ranks = []
    for label, (_, column) in zip(labels, values.items(), strict=True):
        means = column.unstack().reindex(index=methods, columns=folds).dropna().mean(axis=1)
        ranked = means.sort_values(kind="stable").items()
        ranks.append(f"{label}: " + " < ".join(f"{m} {mean:.3f}" for m, mean in ranked))
    return (
        render_table.markdown(table, str, right=table.columns)
        + f"\nRanked by the mean over fold(s) {', '.join(map(str, folds))}: "
        + "; ".join(ranks)
        + ".\n"
        + note
    )


def _same_tests(frame: pd.DataFrame, other: pd.DataFrame, method: str, fold: int) -> bool:
    """Whether two matrices' cells of ``method`` in ``fold`` recorded the same test metrics,
    to the bit."""

    def tested(f: pd.DataFrame) -> list[tuple]:
        cell = f[(f.method == method) & (f.fold.fillna(0) == fold)]
        return sorted(cell[["seed", "metric", "value"]].itertuples(index=False, name=None))

    return tested(frame) == tested(other)


def variant(repo: Path, source: str, reference: str, suffix: str) -> str:
    """Two matrices that differ by one option (``source``: their record folders, comma-separated;
    the second's methods carry ``suffix``), each method's verdict against ``reference`` in both
    (:func:`variants.variant_markdown`), and both folders' records."""
    if source.count(",") != 1:
        raise ConfigError(f"table variant {source}: expected two record folders, comma-separated")
    matrices, note = _matrices(repo, f"table variant {source}", source)
    (_, _, base), (_, _, other) = matrices
    return variant_markdown(base, other, reference, suffix) + note


Matrix = tuple[Path, list[Cell], list[tuple[Cell, dict[str, Any]]]]
"""A record folder's root, its cells and its finished cells with their records."""


def _matrices(repo: Path, table: str, names: str) -> tuple[list[Matrix], str]:
    """The matrices of the record folders ``names`` (comma-separated, under ``repo``), each
    read once, and the line naming their records; a missing folder is a ConfigError naming
    ``table``."""
    matrices, notes = [], []
    for name in names.split(","):
        if not name:
            raise ConfigError(f"{table}: an empty record folder name in {names!r}")
        folder = repo / name
        if not folder.is_dir():
            raise ConfigError(f"{table}: no record folder {folder}")
        cells = matrix_cells(folder)
        done = finished_cells(folder, cells)
        matrices.append((folder, cells, done))
        notes.append(_records_note(name, [r for _, r in done], len(cells)).rstrip(".\n"))
    return matrices, "\nRecords: " + "; ".join(n.removeprefix("Records: ") for n in notes) + ".\n"


def _records_note(source: str, records: Sequence[dict[str, Any]], cells: int) -> str:
    machines = sorted(
        {f"{m.get('cpu')} ({m.get('torch_threads')} threads, torch {m.get('torch')})"
         for r in records if (m := r.get("machine"))}
    )  # fmt: skip
    wall = sum(float(r.get("wall_s", 0.0)) for r in records)
    code = commits_of([r for r in records if r.get("code")], "unrecorded")
    return (
        f"Records: `{source}`, {len(records)} of {cells} cells finished, code {code}, "
        f"{wall / 60:.0f} min of cell wall time"
        + (f" on {'; '.join(machines)}" if machines else "")
        + ".\n"
    )


def refresh(repo: Path, check: bool = False) -> list[str]:
    """Regenerate every marked table of ``repo``'s documents from its records (``check``: write
    nothing); returns the names of the tables that differed."""
    stale = []
    for path in documents(repo):
        if not path.is_file():
            continue
        text = path.read_text()
        parts, end = [], 0
        for match in MARKER.finditer(text):
            options = dict(item.split("=", 1) for item in match["options"].split())
            body = render(repo, match["kind"], match["source"], options)
            if body != match["body"]:
                stale.append(f"{path.relative_to(repo)}: {match['kind']} {match['source']}")
            head = match.group(0).split("\n", 1)[0]
            parts += [text[end : match.start()], f"{head}\n{body}<!-- /table -->"]
            end = match.end()
        updated = "".join([*parts, text[end:]])
        if updated != text and not check:
            path.write_text(updated)
    return stale


def undeclared_tables(repo: Path) -> tuple[list[str], int]:
    """Tables of numbers in ``repo``'s documents that no record makes: those not declared by a
    :data:`HAND_COPIED` comment on the line above (``path:line`` each), and how many are
    declared."""
    undeclared, declared = [], 0
    for path in documents(repo):
        if not path.is_file():
            continue
        lines = MARKER.sub(lambda m: "\n" * m.group(0).count("\n"), path.read_text()).split("\n")
        start = None
        for number, line in enumerate([*lines, ""], 1):
            if line.startswith("|"):
                start = number if start is None else start
                continue
            if start is not None and any(NUMBER.search(t) for t in lines[start - 1 : number - 1]):
                above = lines[start - 2].strip() if start > 1 else ""
                if above.startswith(HAND_COPIED):
                    declared += 1
                else:
                    undeclared.append(f"{path.relative_to(repo)}:{start}")
            start = None
    return undeclared, declared


def copy_records(source: Path, target: Path) -> list[Path]:
    """Copy the records of the matrix, run or test-run folder ``source`` (no checkpoints, no
    logs) into ``target``, replacing what was there; returns the files written."""
    if (source / "matrix.json").is_file():
        names = ["matrix.json", TIMINGS, *(
            str(c.folder(Path(".")) / "results.json") for c in matrix_cells(source)
        )]  # fmt: skip
    elif (source / "results.json").is_file() and (source / "run.json").is_file():
        names = ["results.json", "run.json"]
    elif (source / suite_runs.REPORT).is_file() and (source / suite_runs.FACTS).is_file():
        names = [suite_runs.REPORT, suite_runs.FACTS]
    elif gradients := sorted(source.glob(GRADIENTS)):
        names = [p.name for p in gradients]
    elif (source / data_gap.RECORD).is_file() and (source / data_gap.FACTS).is_file():
        names = [data_gap.RECORD, data_gap.FACTS]
    else:
        raise ConfigError(
            f"--collect {source}: expected a matrix folder (matrix.json), a run folder "
            f"(results.json and run.json), a test-run folder ({suite_runs.REPORT} and "
            f"{suite_runs.FACTS}), a guf-gradient folder ({GRADIENTS}) or a data-gap folder "
            f"({data_gap.RECORD} and {data_gap.FACTS})"
        )
    if target.exists():
        shutil.rmtree(target)
    written = []
    for name in names:
        if (source / name).is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            written.append(Path(shutil.copy2(source / name, target / name)))
    return written
