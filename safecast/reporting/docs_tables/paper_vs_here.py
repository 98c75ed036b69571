"""The README's two results tables: the headline (kind ``headline``: one line per result, the
model beside constant velocity) and the paper's headline results beside what this project
measured (kind ``paper-vs-here``).

The paper-vs-here spec (a JSON list under ``docs/results/``) holds, per row, the result, the
paper's number and its protocol as the paper states them, and either what measures it here
(``here``: a record folder and what to read from it) with this project's protocol, or what
running it here needs (``needs``: data or a device this machine lacks).
What is measured is read from the committed records each time the table is made:

- ``{"records", "method", "metric"}``: the metric of a run (``results.json``) or of a matrix
  method's cells, mean ± std over the folds (a fold's value: the mean over its seeds), constant
  velocity on the same windows beside it;
- ``{"records", "method", "against", "metric"}``: the paired change of ``method`` against
  ``against`` over the folds both finished (``matrix_page.paired_changes``);
- ``{"records", "parameters": method}`` and ``{"records", "timing": method, "against": other}``:
  a compare matrix's parameter count and ms per 128-sample batch (its ``compare.json``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from safecast.core.errors import ConfigError
from safecast.reporting.compare_table import TIMINGS
from safecast.reporting.frame import cells_frame, spread
from safecast.reporting.matrix_page import paired_changes
from safecast.reporting.records import (
    METHODS,
    commit_label,
    commits_of,
    finished_cells,
    matrix_cells,
    read_record,
    record_field,
)

ROWS = ("model", "constant_velocity")
"""The rows of a record that :func:`model_beside_cv` reads: the model, and constant velocity."""
COLUMNS = (
    "result",
    "the paper",
    "the paper's protocol",
    "here",
    "here: protocol, or what it needs",
)


def measured(repo: Path, here: dict[str, Any], source: str) -> tuple[str, str]:
    """What the records at ``here["records"]`` say (the ``here`` kinds of the module docstring),
    and their commits."""
    folder = repo / here["records"]
    if not folder.is_dir():
        raise ConfigError(f"table paper-vs-here {source}: no record folder {folder}")
    if "parameters" in here or "timing" in here:
        path = folder / TIMINGS
        timing = read_record(path)
        commit = commit_label(timing.get("code") or {})
        if "parameters" in here:
            count = record_field(timing, path, "models", here["parameters"], "parameters")
            return f"{count / 1000:.2f} K", commit
        ms = record_field(timing, path, "models", here["timing"], "ms_per_batch")
        other = record_field(timing, path, "models", here["against"], "ms_per_batch")
        label = METHODS[here["against"]].label
        return f"{ms / 1000:.3f} s ({label} {other / 1000:.3f} s)", commit
    if "against" not in here:
        ours, cv, folds, commits = model_beside_cv(folder, here["method"], here["metric"])
        if ours is None:
            raise ConfigError(f"table paper-vs-here {source}: {folder} has no finished "
                              f"{here['method']} cell")  # fmt: skip
        return f"{ours} (CV {cv}{f'; {folds} folds' if (folds or 0) > 1 else ''})", commits
    done = finished_cells(folder, matrix_cells(folder))
    commits = commits_of(record for _, record in done)
    changes = paired_changes(cells_frame(done), here["against"]).set_index("method")
    change = changes.loc[METHODS[here["method"]].label]
    return (f"{change.change:+.1f} % (95 % interval {change.low:+.1f} … {change.high:+.1f}, "
            f"{int(change.pairs)} pairs)", commits)  # fmt: skip


def model_beside_cv(
    folder: Path, method: str | None, metric: str
) -> tuple[str | None, str | None, int | None, str]:
    """``metric`` of the records at ``folder`` beside constant velocity's on the same windows,
    the number of folds and the commits of the records read: a run's test metric
    (``results.json``; folds and method None, the commit of its ``run.json``), or ``method``'s
    mean ± std over the folds its cells of a matrix finished (a fold's value: the mean over its
    seeds; both None and 0 folds where none did), with the commits of those cells and, for an
    ensemble, of the cells it averages."""
    if not (folder / "matrix.json").is_file():
        record = read_record(folder / "results.json")
        ours, cv = (record_field(record, folder / "results.json", row, metric) for row in ROWS)
        return f"{ours:.3f}", f"{cv:.3f}", None, commits_of([read_record(folder / "run.json")])
    done = finished_cells(folder, matrix_cells(folder))
    own = [(c, r) for c, r in done if c.method == method]
    ours, cv = (spread(cells_frame(own), metric, row) for row in ROWS)
    members = {m for c, _ in own for m in c.members()}
    commits = commits_of(r for c, r in done if c.method == method or c in members)
    if ours.empty:
        return None, None, 0, commits
    return ours.text.iloc[0], cv.text.iloc[0], int(ours.n.iloc[0]), commits


def headline_table(repo: Path, source: str) -> pd.DataFrame:
    """One line per result: ``source`` is a JSON list of rows ``{"what", "records", "metric",
    "method" (k-fold records only), "details"}``; the value of :func:`model_beside_cv` (with the
    folds a matrix's finished, or a dash for none), constant velocity beside it, and the records'
    commits."""
    table = []
    for row in read_record(repo / source):
        ours, cv, folds, commits = model_beside_cv(
            repo / row["records"], row.get("method"), row["metric"]
        )
        if folds is not None:
            ours, cv = (f"{t} ({folds} folds)" if folds else "—" for t in (ours, cv))
        table.append((row["what"], ours, cv, f"`{row['records']}` ({commits})", row["details"]))
    columns = ["what", "SafeCast", "constant velocity", "records (commit)", "details"]
    return pd.DataFrame(table, columns=columns).set_index("what")


def paper_vs_here(repo: Path, source: str) -> pd.DataFrame:
    """One row per result of the spec at ``repo/source``: the paper's number and protocol, ours
    from the records (with their commits) and our protocol, or "not run here" and what it
    needs."""
    rows = []
    for row in read_record(repo / source):
        if row.get("here"):
            value, commits = measured(repo, row["here"], source)
            ours = f"{value} [`{row['here']['records']}`, {commits}]"
            protocol = row["here_protocol"]
        else:
            ours, protocol = "not run here", f"needs {row['needs']}"
        rows.append([row["result"], row["paper"], row["paper_protocol"], ours, protocol])
    return pd.DataFrame(rows, columns=list(COLUMNS)).set_index("result")
