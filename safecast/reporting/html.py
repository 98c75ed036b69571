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
import html
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from safecast.reporting import render
from safecast.reporting.headline import (
    Results,
    headline,
    headline_title,
    metric_table,
    other_errors,
    safety,
)
from safecast.reporting.render import fixed

CURVES = ("loss", "mse", "nll", "rmse_avg", "wsade", "ade")
"""Series of the CSV log drawn as learning curves (under ``train/`` and ``val/``)."""
STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
table { border-collapse: collapse; margin: 1em 0; display: block; max-width: 100%;
  overflow-x: auto; }
th, td { border: 1px solid #ccc; padding: 4px 10px; text-align: left; }
th.num, td.num { text-align: right; font-variant-numeric: tabular-nums; }
caption { text-align: left; font-weight: 600; padding: 4px 0; }
img { max-width: 100%; border: 1px solid #eee; margin: 0.5em 0; }
pre { background: #f6f6f6; padding: 1em; overflow-x: auto; font-size: 12px; }
.wide { max-width: 100%; overflow-x: auto; }
details { margin: 1em 0; }
dl.run { display: grid; grid-template-columns: max-content 1fr; gap: 2px 1em; }
dl.run dt { font-weight: 600; } dl.run dd { margin: 0; overflow-wrap: anywhere; }
"""


def _image(name: str, png: bytes) -> str:
    """The PNG bytes ``png`` inline (a ``data:`` URI), ``name`` its alternative text."""
    uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
    return f'<img alt="{html.escape(name)}" src="{uri}">'


def learning_curves(metrics_csv: Path | None) -> bytes | None:
    """PNG of the train/val series of a Lightning CSV log: training against the step, validation
    (one point per epoch) against the epoch; a panel only for the stage the log holds (a short
    run logs no training step); None if it holds neither or there is no log."""
    if metrics_csv is None or not metrics_csv.is_file():
        return None
    log = pd.read_csv(metrics_csv)
    panels = []
    for stage, title, axis in (("train", "training", "step"), ("val", "validation", "epoch")):
        x = log[axis].fillna(0) if axis in log else pd.Series(0.0, log.index)
        keys = sorted(f"{stage}/{name}" for name in CURVES if f"{stage}/{name}" in log)
        if drawn := {key: log[key].set_axis(x).dropna() for key in keys if log[key].notna().any()}:
            panels.append((title, axis, drawn))
    if not panels:
        return None
    fig = render.figure(4 * len(panels), 3.5)
    for k, (title, axis, drawn) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        for key, points in drawn.items():
            ax.plot(points.index, points, "-" if axis == "step" else "o-", ms=3, label=key)
        ax.set(title=title, xlabel=axis)
        ax.grid(True, color="0.9")
        ax.legend(fontsize=7)
    buffer = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()


def _fact(value: Any) -> str:
    """One fact of the run as text: strings as they are, records (code, machine) as
    ``key: value`` pairs."""
    if isinstance(value, Mapping):
        return ", ".join(f"{k}: {_fact(v)}" for k, v in value.items())
    return "—" if value is None else str(value)


def raw_table(results: Results) -> str:
    """Every metric key of every row (the contents of ``results.json``)."""
    keys = sorted({k for values in results.values() for k in values})
    return render.html_table(metric_table(results, {k: k for k in keys}), fixed(3))


def write_report_page(
    path: Path,
    title: str,
    results: Results,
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
    parts += [f"<h2>{html.escape(headline_title(results))} on the test split</h2>",
              render.html_table(headline(results))]  # fmt: skip
    parts += ["<h2>Other errors (m; NLL in nats)</h2>", render.html_table(other_errors(results))]
    parts += ["<h2>Safety and calibration (%)</h2>", render.html_table(safety(results), fixed(1))]
    if curves := learning_curves(metrics_csv):
        parts += ["<h2>Learning curves</h2>", _image("learning curves", curves)]
    images = [Path(f) for f in figures if Path(f).suffix == ".png"]
    parts += ["<h2>Figures</h2>"] if images else []
    parts += [f"<h3>{html.escape(image.stem)}</h3>{figure_html(image)}" for image in images]
    parts += [
        "<details><summary>Every metric (results.json)</summary>", raw_table(results),
        "</details>",
        "<details><summary>Configuration</summary>",
        f"<pre>{html.escape(config_text)}</pre></details>",
    ]  # fmt: skip
    return write_page(path, title, parts)


def figure_html(figure: Path) -> str:
    """The PNG ``figure`` inline, with its name as the alternative text."""
    return _image(figure.stem, figure.read_bytes())


def links_html(paths: Sequence[str]) -> str:
    """A list of links to ``paths`` (relative to the page)."""
    return "<ul>" + "".join(
        f'<li><a href="{html.escape(p)}">{html.escape(p)}</a></li>' for p in paths
    ) + "</ul>"  # fmt: skip


def write_page(path: Path, title: str, parts: Sequence[str]) -> Path:
    """Write the page ``title`` of the HTML ``parts`` (the report's style inline) to ``path``."""
    page = (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{STYLE}</style></head>"
        f"<body>{''.join(parts)}</body></html>"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path
