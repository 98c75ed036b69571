"""The one results frame under every matrix table: the records of finished cells as a tidy
pandas DataFrame (a row per cell, result row and metric), and the aggregations every table
shares — the mean of the seeds inside each fold, then the mean ± std over folds.

A matrix without folds counts as one fold (0); its tables spread over the seeds instead
(``by="seed"``). The standard deviation is the sample one (ddof 1), undefined (NaN) for one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pandas as pd

from safecast.reporting.headline import ROW_NAMES
from safecast.reporting.records import METHODS, Cell

Finished = tuple[Cell, dict[str, Any]]
"""A finished cell and its record (:func:`records.finished_cells`)."""
COLUMNS = ("method", "label", "seed", "fold", "row", "metric", "value")
"""The frame's columns: the cell's method key and label, seed, fold (NA without folds), the
result row (``model`` or a kinematic reference), the metric and its value."""


def cells_frame(done: Sequence[Finished]) -> pd.DataFrame:
    """The finished cells' metrics (``records.finished_cells``), tidy: one row per cell, result
    row (``model`` or a reference) and metric, in the cells' order."""
    rows = [
        (cell.method, METHODS[cell.method].label, cell.seed, cell.fold, row, metric, value)
        for cell, record in done
        for row in ("model", *(k for k in ROW_NAMES if k != "model"))
        for metric, value in (record.get(row) or {}).items()
        if isinstance(value, int | float) and not isinstance(value, bool)
    ]
    return pd.DataFrame(rows, columns=list(COLUMNS)).astype({"fold": "Int64", "value": float})


def _picked(frame: pd.DataFrame, metric: str, row: str) -> pd.DataFrame:
    picked = frame[(frame.metric == metric) & (frame.row == row)]
    return picked.assign(fold=picked.fold.fillna(0).astype(int))


def values_by(
    frame: pd.DataFrame, metric: str, row: str = "model", by: str = "fold"
) -> pd.DataFrame:
    """``metric`` of ``row`` per method (rows, in first-seen order) and fold (columns), the mean
    over the seeds of that fold; ``by="seed"``: per seed, the mean over its folds. NaN where a
    method has not finished one."""
    picked = _picked(frame, metric, row)
    table = picked.groupby(["method", by], sort=False).value.mean().unstack(by)
    return table.reindex(columns=sorted(table.columns))


def spread(frame: pd.DataFrame, metric: str, row: str = "model", by: str = "fold") -> pd.DataFrame:
    """Per method (in first-seen order): ``mean`` and ``std`` over its finished folds (or seeds)
    of :func:`values_by`, their number ``n`` and ``text``, the two as the tables print them
    (``mean ± std``, three decimals; the mean alone where the std is undefined)."""
    values = values_by(frame, metric, row, by)
    mean, std = values.mean(axis=1), values.std(axis=1, ddof=1)
    text = mean.map("{:.3f}".format) + std.map(" ± {:.3f}".format).where(std.notna(), "")
    return pd.DataFrame({"mean": mean, "std": std, "n": values.notna().sum(axis=1), "text": text})


def spread_table(
    frame: pd.DataFrame, metrics: Sequence[str], by: str = "fold", methods: Sequence[str] = ()
) -> pd.DataFrame:
    """The :func:`spread` text (``mean ± std``) of each of ``metrics`` (columns, by key) of the
    ``model`` row per method (rows: ``methods``, or every method in first-seen order)."""
    index = list(methods) or list(dict.fromkeys(frame.method))
    return pd.DataFrame({m: spread(frame, m, by=by).text.reindex(index) for m in metrics}, index)


def seed_values(frame: pd.DataFrame, metric: str, row: str = "model") -> dict[str, dict]:
    """``{method: {fold: {seed: value}}}`` of ``metric`` in ``row`` (fold 0 without folds):
    what the paired comparisons pair."""
    found: dict[str, dict[int, dict[int, float]]] = {}
    for item in _picked(frame, metric, row).itertuples(index=False):
        found.setdefault(item.method, {}).setdefault(item.fold, {})[int(item.seed)] = item.value
    return found


def references_as_methods(frame: pd.DataFrame, references: Sequence[str]) -> pd.DataFrame:
    """The ``model`` rows, and the rows of each kinematic reference as a method of that name
    (one value per fold: the mean over every cell of the fold), all as row ``model``."""
    picked = frame[frame.row.isin(list(references))]
    both = pd.concat([frame[frame.row == "model"], picked.assign(method=picked.row)])
    return both.assign(row="model")
