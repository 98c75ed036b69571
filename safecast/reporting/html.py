"""A run's static report: ``<run>/report.html``, one self-contained file (inline CSS, images as
``data:`` URIs; no script, no server, no network) that opens with a double click.

It opens with what the run was (command, data, commit, budget, wall time, machine) and the
paper-layout table (RMSE per horizon and AVG, the constant-velocity references beside), then
safety and calibration with readable column names, the learning curves from the CSV log and the
figures passed in (``safecast.reporting.figures``); every raw metric and the resolved
configuration come last, folded.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from safecast.reporting.tables import ROW_NAMES, SAFETY_COLUMNS

CURVES = ("loss", "mse", "nll", "rmse_avg", "wsade", "ade")
"""Series of the CSV log drawn as learning curves (under ``train/`` and ``val/``)."""
STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #ccc; padding: 4px 10px; text-align: right; }
th:first-child, td:first-child { text-align: left; }
img { max-width: 100%; border: 1px solid #eee; margin: 0.5em 0; }
pre { background: #f6f6f6; padding: 1em; overflow-x: auto; font-size: 12px; }
.wide { max-width: 100%; overflow-x: auto; }
details { margin: 1em 0; }
dl.run { display: grid; grid-template-columns: max-content 1fr; gap: 2px 1em; }
dl.run dt { font-weight: 600; } dl.run dd { margin: 0; overflow-wrap: anywhere; }
"""


def _png_uri(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def learning_curves(metrics_csv: Path) -> bytes | None:
    """PNG of every train/val series in a Lightning CSV log against the step; None if empty."""
    if not metrics_csv.is_file():
        return None
    series: dict[str, list[tuple[float, float]]] = {}
    with metrics_csv.open() as handle:
        for row in csv.DictReader(handle):
            step = float(row.get("step") or 0)
            for key, value in row.items():
                stage, _, name = key.partition("/")
                if value and stage in ("train", "val") and name in CURVES:
                    series.setdefault(key, []).append((step, float(value)))
    if not series:
        return None
    fig = Figure(figsize=(8, 3.5), dpi=100)
    FigureCanvasAgg(fig)
    train, val = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for key, points in sorted(series.items()):
        ax = train if key.startswith("train/") else val
        xs, ys = zip(*points, strict=True)
        ax.plot(xs, ys, "-" if ax is train else "o-", ms=3, label=key)
    for ax, title in ((train, "training"), (val, "validation (per epoch)")):
        ax.set_title(title)
        ax.set_xlabel("step")
        ax.grid(True, color="0.9")
        ax.legend(fontsize=7)
    buffer = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()


def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """An HTML table (escaped) inside a box that scrolls rather than overflows the page."""
    header = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(cell)}</td>" for cell in row) + "</tr>" for row in rows
    )
    return f'<div class="wide"><table><tr>{header}</tr>{body}</table></div>'


def _fact(value: Any) -> str:
    """One fact of the run as text: strings as they are, records (code, machine) as JSON."""
    return value if isinstance(value, str) else json.dumps(value, default=str)


def _value(values: Mapping[str, float], key: str, scale: float = 1.0, digits: int = 2) -> str:
    return f"{values[key] * scale:.{digits}f}" if key in values else "—"


def horizon_table(results: Mapping[str, Mapping[str, float]], horizons_s: Sequence[float]) -> str:
    """The paper's layout: one row per model, RMSE (m) at each horizon and their average."""
    keys = [(f"{h:g} s", f"rmse_{h:g}s") for h in horizons_s] + [("AVG", "rmse_avg")]
    rows = [
        [ROW_NAMES.get(name, name), *(_value(values, key) for _, key in keys)]
        for name, values in results.items()
    ]
    return _table(["Model", *(label for label, _ in keys)], rows)


def safety_table(results: Mapping[str, Mapping[str, float]]) -> str:
    """Safety and calibration in %, with the column names of ``results.md``."""
    rows = [
        [ROW_NAMES.get(name, name), *(_value(values, key, 100, 1) for _, key in SAFETY_COLUMNS)]
        for name, values in results.items()
    ]
    return _table(["Model", *(label for label, _ in SAFETY_COLUMNS)], rows)


def raw_table(results: Mapping[str, Mapping[str, float]]) -> str:
    """Every metric key of every row (the contents of ``results.json``)."""
    keys = sorted({k for values in results.values() for k in values})
    rows = [
        [ROW_NAMES.get(name, name), *(_value(values, k, digits=3) for k in keys)]
        for name, values in results.items()
    ]
    return _table(["Model", *keys], rows)


def write_report(
    path: Path,
    title: str,
    results: Mapping[str, Mapping[str, float]],
    horizons_s: Sequence[float],
    facts: Mapping[str, Any],
    config_text: str,
    metrics_csv: Path | None = None,
    figures: Sequence[Path] = (),
) -> Path:
    """Write the self-contained report to ``path`` and return it. ``facts``: what the run was,
    one line each (shown first); of ``figures``, the PNGs are drawn."""
    listed = "".join(
        f"<dt>{html.escape(str(k))}</dt><dd>{html.escape(_fact(v))}</dd>" for k, v in facts.items()
    )
    parts = [f"<h1>{html.escape(title)}</h1>", f'<dl class="run">{listed}</dl>']
    parts += ["<h2>RMSE (m) on the test split</h2>", horizon_table(results, horizons_s)]
    parts += ["<h2>Safety and calibration (%)</h2>", safety_table(results)]
    curves = learning_curves(metrics_csv) if metrics_csv else None
    if curves:
        parts += [
            "<h2>Learning curves</h2>",
            f'<img alt="learning curves" src="{_png_uri(curves)}">',
        ]
    images = [Path(f) for f in figures if Path(f).suffix == ".png"]
    if images:
        parts.append("<h2>Figures</h2>")
        for figure in images:
            name = html.escape(Path(figure).stem)
            uri = _png_uri(Path(figure).read_bytes())
            parts.append(f'<h3>{name}</h3><img alt="{name}" src="{uri}">')
    parts += [
        "<details><summary>Every metric (results.json)</summary>", raw_table(results),
        "</details>",
        "<details><summary>Configuration</summary>",
        f"<pre>{html.escape(config_text)}</pre></details>",
    ]  # fmt: skip
    return _write_page(path, title, parts)


def write_matrix_report(
    path: Path, title: str, summary: str, cells: Sequence[str], figure: Path | None = None
) -> Path:
    """A matrix's page: its summary table (markdown, as text), its figure and a link to every
    cell's own ``report.html`` (``cells``: paths relative to ``path``'s folder)."""
    parts = [f"<h1>{html.escape(title)}</h1>", f"<pre>{html.escape(summary)}</pre>"]
    if figure is not None and figure.is_file():
        parts.append(
            f'<img alt="{html.escape(figure.stem)}" src="{_png_uri(figure.read_bytes())}">'
        )
    links = "".join(f'<li><a href="{html.escape(c)}">{html.escape(c)}</a></li>' for c in cells)
    parts += ["<h2>Cells</h2>", f"<ul>{links}</ul>"]
    return _write_page(path, title, parts)


def _write_page(path: Path, title: str, parts: Sequence[str]) -> Path:
    page = (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{STYLE}</style></head>"
        f"<body>{''.join(parts)}</body></html>"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path
