"""What every matrix (``ablation``, ``compare``, ``kfold``) writes beside its markdown summary: the
tidy table of its finished cells (``<kind>.csv``: one row per cell, row and metric), a figure
(``<kind>.png``) and its HTML page (``<kind>.html``: the summary's tables as HTML tables, the
figure, links to the cells that wrote a report).

The figure of an ablation is each method's paired change against the reference on the primary
metric (WSADE, else RMSE AVG) with its 95 % t interval, the paper's change (its NGSIM table,
mean over 1, 3 and 5 s) beside it; that of ``compare`` and ``kfold`` is the primary metric per
model, each fold's (or seed's) value and their mean ± std, the constant-velocity reference
beside.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from pathlib import Path

import markdown as markdown_html
import numpy as np
import pandas as pd

from safecast.reporting.frame import (
    Finished,
    cells_frame,
    references_as_methods,
    seed_values,
    spread,
    values_by,
)
from safecast.reporting.headline import ROW_NAMES
from safecast.reporting.html import figure_html, links_html, write_page
from safecast.reporting.matrix_tables import (
    CONFIDENCE,
    METHOD_LABELS,
    against,
    metric_label,
    paper_change,
    primary_metric,
)
from safecast.reporting.records import METHODS, Cell
from safecast.reporting.render import figure, save_figure

PAPER_ABLATION_RMSE = {
    "A": (0.42, 1.56, 3.22), "B": (0.42, 1.49, 3.02), "C": (0.45, 1.49, 2.96),
    "D": (0.43, 1.71, 3.70), "E": (0.40, 1.45, 2.93), "F": (0.42, 1.51, 3.01),
    "G": (0.40, 1.42, 2.89),
}  # fmt: skip
"""The paper's ablation (its Table "ablation_comparison": NGSIM, RMSE in m at 1, 3 and 5 s)."""


def paired_changes(frame: pd.DataFrame, reference: str) -> pd.DataFrame:
    """Per method, the paired change (%) of the primary metric against ``reference``: the mean
    change, its :data:`CONFIDENCE` t interval (pairs as the tables pair them:
    ``matrix_tables.against``), the pairs, and the paper's change where it tables the method."""
    values = seed_values(frame, primary_metric(set(frame.metric)))
    rows = []
    for method, compared in against(values, reference).items():
        if method == reference:
            continue
        low, high = compared.interval(CONFIDENCE) or (math.nan, math.nan)
        tabled = {method, reference} <= PAPER_ABLATION_RMSE.keys()
        rows.append({
            "method": METHODS[method].label, "change": compared.delta_pct,
            "low": low, "high": high, "pairs": compared.pairs,
            "paper": paper_change(PAPER_ABLATION_RMSE, method, reference) if tabled else math.nan,
        })  # fmt: skip
    return pd.DataFrame(rows)


def change_figure(changes: pd.DataFrame, key: str, reference: str, path: Path) -> Path | None:
    """Each method's paired change with its interval (ours) and the paper's change."""
    if changes.empty:
        return None
    fig = figure(7, 0.5 * len(changes) + 1.6, dpi=110)
    ax = fig.add_subplot()
    y = np.arange(len(changes))[::-1]
    error = np.vstack([changes.change - changes.low, changes.high - changes.change])
    ax.errorbar(changes.change, y, xerr=np.nan_to_num(error), fmt="o", capsize=3,
                label=f"here: paired Δ, {CONFIDENCE:.0%} interval")  # fmt: skip
    ax.plot(
        changes.paper, y, "s", mfc="none", color="C3", label="the paper (NGSIM RMSE at 1, 3, 5 s)"
    )
    ax.axvline(0, color="0.5", lw=0.8)
    ax.set_yticks(y, changes.method)
    ax.set_xlabel(f"change of {metric_label(key)} against {METHODS[reference].label} (%)")
    ax.grid(axis="x", color="0.9")
    ax.legend(fontsize=8, loc="best")
    return save_figure(fig, path)


def spread_figure(frame: pd.DataFrame, path: Path) -> Path:
    """The primary metric per model: each fold's value (without folds, each seed's) and their
    mean ± std, the constant-velocity reference (last two points) on the same windows beside."""
    key = primary_metric(set(frame.metric))
    by = "fold" if frame.fold.notna().any() else "seed"
    both = references_as_methods(frame, ["constant_velocity"])
    values, spreads = values_by(both, key, by=by), spread(both, key, by=by)
    fig = figure(7, 0.45 * len(values) + 1.6, dpi=110)
    ax = fig.add_subplot()
    for y, method in enumerate(reversed(values.index)):
        dots = values.loc[method].dropna()
        ax.plot(dots, [y] * len(dots), "o", color="0.6", ms=4)
        xerr = [np.nan_to_num(spreads["std"][method])]
        ax.errorbar([spreads["mean"][method]], [y], xerr=xerr, fmt="D", color="C0", capsize=4)
    labels = {**METHOD_LABELS, **ROW_NAMES}
    ax.set_yticks(range(len(values)), [labels[m] for m in reversed(values.index)])
    ax.set_xlabel(f"{metric_label(key)} (m): folds or seeds (grey), mean ± std (blue)")
    ax.grid(axis="x", color="0.9")
    return save_figure(fig, path)


def write_outputs(
    root: Path, kind: str, summary: str, done: Sequence[Finished],
    cells: Sequence[Cell], reference: str, drawn: Path | None = None,
) -> list[Path]:  # fmt: skip
    """The matrix's files beside its summary: ``<kind>.csv`` (``frame.cells_frame``),
    ``<kind>.png`` (its figure) unless the summary's own report drew it (``drawn``), an
    ablation's paired changes (:func:`change_figure`; ``ablation_change.png`` beside a drawn
    figure), and ``<kind>.html`` with every figure; returns what it wrote."""
    frame = cells_frame(done)
    frame.to_csv(root / f"{kind}.csv", index=False)
    written = [root / f"{kind}.csv"]
    figures = [drawn]
    if not frame.empty and kind == "ablation":
        key = primary_metric(set(frame.metric))
        png = root / ("ablation_change.png" if drawn is not None else "ablation.png")
        figures.append(change_figure(paired_changes(frame, reference), key, reference, png))
    elif not frame.empty and drawn is None:
        figures.append(spread_figure(frame, root / f"{kind}.png"))
    figures = [f for f in figures if f is not None]
    written += [f for f in figures if f != drawn]
    reports = [c.folder(Path(".")) / "report.html" for c in cells]
    links = [str(r) for r in reports if (root / r).is_file()]
    title = f"safecast {kind}: {root}"
    written.append(matrix_page(root / f"{kind}.html", title, summary, links, figures))
    return written


def matrix_page(
    path: Path, title: str, summary: str, cells: Sequence[str], figures: Sequence[Path]
) -> Path:
    """A matrix's page: its summary (markdown, its tables drawn as HTML tables), its figures,
    and a link to each of ``cells`` (reports that exist, relative to ``path``'s folder)."""
    body = markdown_html.markdown(summary, extensions=["tables"], output_format="html")
    parts = [f"<h1>{html.escape(title)}</h1>", body]
    parts += [figure_html(figure) for figure in figures]
    parts += ["<h2>Cells</h2>", links_html(cells) if cells else "<p>No cell report yet.</p>"]
    return write_page(path, title, parts)
