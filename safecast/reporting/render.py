"""Every table as a pandas DataFrame, rendered in one place per format: markdown (``results.md``,
the docs), HTML (``report.html``, the matrix pages) and the console (rich); and the Agg canvas
every figure is drawn on and saved from.

A frame's index labels its rows (its name heads the first column); numbers are formatted by
one function of the cell (:func:`significant` by default), text is shown as it is, and a
missing value (NaN, None) is "—".
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Collection, Mapping, Sequence
from numbers import Integral, Real
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from rich.table import Table

if TYPE_CHECKING:
    from matplotlib.figure import Figure

Format = Callable[[Any], str]


def significant(value: Any, digits: int = 4) -> str:
    """``value`` with ``digits`` significant digits (a real number; an integer whole), as it is
    (text), "—" (missing)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if isinstance(value, Integral) and not isinstance(value, bool):
        return str(value)
    if isinstance(value, Real):
        return f"{float(value):#.{digits}g}".rstrip(".")
    return str(value)


def fixed(digits: int) -> Format:
    """A cell format with ``digits`` decimals ("—" for a missing value)."""
    return lambda v: "—" if v is None or v != v else f"{v:.{digits}f}"


def _cells(frame: pd.DataFrame, fmt: Format) -> tuple[list[str], list[list[str]], list[bool]]:
    """The heading, the rows as text and which columns are numeric (right-aligned)."""
    head = [str(frame.index.name or ""), *map(str, frame.columns)]
    rows = [[str(label), *map(fmt, values)] for label, *values in frame.itertuples(name=None)]
    numeric = [False, *(pd.api.types.is_numeric_dtype(t) for t in frame.dtypes)]
    return head, rows, numeric


def markdown(
    frame: pd.DataFrame, fmt: Format = significant, right: Collection[str] | None = None
) -> str:
    """A GitHub markdown table, ending in a newline; right-aligned: the ``right`` columns (the
    index's name too; by default the numeric ones: a column of numbers formatted as text names
    itself here)."""
    head, rows, numeric = _cells(frame, fmt)
    if right is not None:
        numeric = [column in right for column in (frame.index.name, *frame.columns)]
    rule = "|" + "".join("---:|" if right else "---|" for right in numeric)
    lines = [_row(head), rule, *map(_row, rows)]
    return "\n".join(lines) + "\n"


def _row(cells: list[str]) -> str:
    """One markdown table row (an empty cell as one space), its cells' pipes escaped (GitHub's
    tables split on them, inside code spans too)."""
    escaped = [cell.replace("|", "\\|") for cell in cells]
    return "|" + "|".join(f" {cell} " if cell else " " for cell in escaped) + "|"


def html_table(frame: pd.DataFrame, fmt: Format = significant, caption: str = "") -> str:
    """An escaped HTML table (numeric columns right-aligned) in a box that scrolls rather than
    overflows the page."""
    head, rows, numeric = _cells(frame, fmt)
    align = [' class="num"' if right else "" for right in numeric]
    header = "".join(f"<th{a}>{html.escape(h)}</th>" for h, a in zip(head, align, strict=True))
    body = "".join(
        "<tr>" + "".join(f"<td{a}>{html.escape(c)}</td>" for c, a in zip(row, align, strict=True))
        + "</tr>"
        for row in rows
    )  # fmt: skip
    title = f"<caption>{html.escape(caption)}</caption>" if caption else ""
    return f'<div class="wide"><table>{title}<tr>{header}</tr>{body}</table></div>'


def console(frame: pd.DataFrame, title: str = "", fmt: Format = significant) -> Table:
    """A rich table; the width follows the content, also when the output is piped."""
    head, rows, numeric = _cells(frame, fmt)
    table = Table(title=title or None)
    for name, right in zip(head, numeric, strict=True):
        table.add_column(name, justify="right" if right else "left", no_wrap=True)
    for row in rows:
        table.add_row(*row)
    return table


def figure(width: float, height: float, dpi: int = 100) -> Figure:
    """A matplotlib figure of ``width`` × ``height`` inches on the Agg canvas (no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: Path) -> Path:
    """``fig`` laid out tightly and written to ``path`` as PNG (its folder made); ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, format="png", bbox_inches="tight")
    return path


def horizon_figure(
    horizons: Sequence[float],
    curves: Mapping[str, tuple[Sequence[float], Sequence[float] | None]],
    cv: Sequence[float],
    path: Path,
) -> Path:
    """RMSE against the horizon (s): each curve of ``curves`` (label → its means and, where
    given, their std as error bars) and constant velocity's, dashed."""
    fig = figure(6.4, 4.2, dpi=120)
    ax = fig.add_subplot()
    for label, (mean, std) in curves.items():
        error = None if std is None else np.nan_to_num(np.asarray(std, dtype=float))
        ax.errorbar(horizons, mean, yerr=error, label=label, capsize=3, marker="o", markersize=3)
    ax.plot(horizons, cv, "k--", label="Constant velocity")
    ax.set(xlabel="horizon (s)", ylabel="RMSE (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)
