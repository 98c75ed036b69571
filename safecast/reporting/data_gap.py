"""The table, figure and record of ``safecast data-stats --compare_config``: two datasets'
driving features side by side (:mod:`safecast.data.distribution_gap`).

The record is ``data_gap.csv`` (one row per feature: each side's count, mean, std and
percentiles, the Wasserstein distance and the KS statistic) and ``data_gap.json`` (the command,
the two labels, what each side holds, the code, the machine and the wall time); the ``data-gap``
table kind of ``safecast tables`` renders them as the command's own ``data_gap.md`` does.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from rich.table import Table

from safecast.core.errors import ConfigError
from safecast.core.io import atomic_write_text
from safecast.data.distribution_gap import FEATURES, PERCENTILES
from safecast.reporting import render
from safecast.reporting.records import read_record, run_note

RECORD = "data_gap.csv"
"""The per-feature numbers."""
FACTS = "data_gap.json"
"""The command, labels, counts, code, machine and wall time beside them."""
FIGURE = "data_gap.png"
"""Both histograms of every feature."""
ZERO = 1e-6
"""Numbers of the table smaller than this (in the feature's unit) are shown as 0."""


def _number(value: Any) -> str:
    """Three significant digits; below :data:`ZERO` in size, 0 (a float's rounding residue)."""
    return render.significant(0.0 if abs(value) < ZERO else value, 3)


def gap_rows(frame: pd.DataFrame, labels: Sequence[str]) -> pd.DataFrame:
    """The table as text: per feature its unit, both counts, each side's mean ± std and
    percentiles, the Wasserstein distance and the KS statistic."""
    sizes = frame[[f"{label} n" for label in labels]]
    counts = sizes.map(lambda n: "—" if pd.isna(n) else f"{int(n):,}").agg(" / ".join, axis=1)
    table = pd.DataFrame({"unit": frame.unit, f"n ({' / '.join(labels)})": counts})
    numbers = frame.select_dtypes("number").map(_number)
    percentiles = " / ".join(f"p{p}" for p in PERCENTILES)
    for label in labels:
        table[f"{label} mean ± std"] = numbers[f"{label} mean"] + " ± " + numbers[f"{label} std"]
        columns = [f"{label} p{p}" for p in PERCENTILES]
        table[f"{label} {percentiles}"] = numbers[columns].agg(" / ".join, axis=1)
    table["Wasserstein"], table["KS"] = numbers.wasserstein, numbers.ks
    return table.rename_axis("feature")


def gap_markdown(frame: pd.DataFrame, labels: Sequence[str]) -> str:
    """The Markdown table of :func:`gap_rows` (numbers right-aligned)."""
    table = gap_rows(frame, labels)
    return render.markdown(table, str, right=[c for c in table.columns if c != "unit"])


def gap_console(frame: pd.DataFrame, labels: Sequence[str]) -> Table:
    """The same table for the console."""
    return render.console(gap_rows(frame, labels), f"{labels[0]} against {labels[1]}", str)


def _edges(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shared histogram bins: one per value of a feature with few, else 40 from the lower of
    the two sides' 0.5th percentiles to the higher of their 99.5th."""
    values = np.unique(np.concatenate([a, b]))
    if values.size <= 12:
        middles = (values[1:] + values[:-1]) / 2
        width = np.diff(values).min(initial=1.0)
        return np.concatenate([[values[0] - width / 2], middles, [values[-1] + width / 2]])
    low = min(np.percentile(a, 0.5), np.percentile(b, 0.5))
    high = max(np.percentile(a, 99.5), np.percentile(b, 99.5))
    return np.linspace(low, high, 41) if high > low else np.linspace(low - 0.5, low + 0.5, 41)


def gap_figure(
    values: Sequence[dict[str, np.ndarray]], frame: pd.DataFrame, labels: Sequence[str],
    path: Path,
) -> Path:  # fmt: skip
    """One panel per feature, both sides' histograms (density, log scale, each side's values
    beyond both sides' 0.5–99.5 percentiles left out) and the two distances in its title."""
    fig = render.figure(19, 7.5)
    axes = fig.subplots(2, (len(FEATURES) + 1) // 2).ravel()
    for ax, feature in zip(axes, FEATURES, strict=False):
        a, b = (side[feature.name] for side in values)
        if a.size and b.size:
            edges = _edges(a, b)
            for side, label, colour in zip((a, b), labels, ("C0", "C3"), strict=True):
                ax.hist(side, edges, density=True, histtype="step", lw=1.6, color=colour,
                        label=f"{label} ({side.size:,})")  # fmt: skip
            ax.set_yscale("log")
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no values on one side", ha="center", transform=ax.transAxes)
        row = frame.loc[feature.name]
        ax.set_title(
            f"{feature.name}\nW {_number(row['wasserstein'])} {feature.unit}, "
            f"KS {_number(row['ks'])}", fontsize=10,
        )  # fmt: skip
        ax.set_xlabel(f"{feature.unit} (one value per {feature.per})", fontsize=9)
    for ax in axes[len(FEATURES) :]:
        ax.set_visible(False)
    axes[0].set_ylabel("density (log)")
    axes[len(axes) // 2].set_ylabel("density (log)")
    return render.save_figure(fig, path)


def write_gap_record(
    out: Path, frame: pd.DataFrame, facts: dict[str, Any], labels: Sequence[str]
) -> list[Path]:
    """``data_gap.csv``, ``data_gap.json`` and ``data_gap.md`` in ``out``; returns them."""
    csv = out / RECORD
    frame.to_csv(csv)
    written = [csv, atomic_write_text(out / FACTS, json.dumps(facts, indent=2, default=str))]
    text = gap_markdown(frame, labels) + "\n" + run_note(str(out), facts)
    return [*written, atomic_write_text(out / "data_gap.md", text)]


def read_gap_record(folder: Path) -> tuple[pd.DataFrame, dict[str, Any], list[str]]:
    """The per-feature frame, the facts and the two labels of the record in ``folder``."""
    facts = read_record(folder / FACTS)
    labels = facts.get("labels")
    if not (isinstance(labels, list) and len(labels) == 2):
        raise ConfigError(f"record {folder / FACTS}: labels is not a list of two names")
    try:
        frame = pd.read_csv(folder / RECORD, index_col="feature")
    except FileNotFoundError:
        raise ConfigError(f"record {folder / RECORD} is missing") from None
    except (ValueError, pd.errors.ParserError) as error:
        message = f"not the table data-stats writes ({error})"
        raise ConfigError(f"record {folder / RECORD}: {message}") from None
    missing = {"unit", "wasserstein", "ks", *(f"{k} mean" for k in labels)} - set(frame.columns)
    if missing:
        raise ConfigError(f"record {folder / RECORD}: no column {', '.join(sorted(missing))}")
    return frame, facts, labels


def gap_table(folder: Path, source: str) -> str:
    """The ``data-gap`` table kind: the table of the record in ``folder`` and its note."""
    frame, facts, labels = read_gap_record(folder)
    return gap_markdown(frame, labels) + "\n" + run_note(source, facts)


def steps_table(folders: dict[str, Path]) -> str:
    """The ``data-gap-steps`` table kind: per feature, each record's KS statistic (its
    Wasserstein distance in brackets), one column per record (its first label), all against the
    same second side; then one note line per record (``folders`` maps each source to its
    folder)."""
    columns, notes, against = {}, [], set()
    for source, folder in folders.items():
        frame, facts, labels = read_gap_record(folder)
        against.add(labels[1])
        cells = [f"{_number(r.ks)} ({_number(r.wasserstein)} {r.unit})" for r in frame.itertuples()]
        columns[labels[0]] = pd.Series(cells, index=frame.index)
        notes.append(run_note(source, facts))
    if len(against) != 1:
        raise ConfigError(f"table data-gap-steps: the records compare against {sorted(against)}, "
                          "not one dataset")  # fmt: skip
    table = pd.DataFrame(columns)  # aligned by feature, whatever each record's row order
    table.index.name = f"feature: KS (Wasserstein) against {against.pop()}"
    return render.markdown(table, str, right=list(columns)) + "\n" + "".join(notes)
