"""A run's ``results.md``, the parameters per block of SafeCast, and the learned GUF noise of
finished runs and what moves it."""

from __future__ import annotations

import json
import statistics
from collections.abc import Mapping, Sequence
from functools import reduce
from operator import getitem
from pathlib import Path
from typing import Any

import pandas as pd

from safecast.models.safecast import GUF_FEATURES, SafeCast, SafeCastConfig, parameter_table
from safecast.reporting import render
from safecast.reporting.headline import Results, headline, headline_title, other_errors, safety
from safecast.reporting.render import fixed

POINT_FORECASTS = {"mode": "most probable mode", "mixture_mean": "mixture mean"}
"""How ``results.md`` names ``model.evaluation.point_forecast``."""


BLOCK_LABELS = {
    "intention_gat": "intention-aware GAT (DIG)",
    "safety_gat": "safety spatial GAT (DSG)",
    "merged_gat": "merged GAT",
    "spatial_merge": "spatial merge (Conv2D + MLP → F_IS)",
    "temporal_encoder": "temporal encoder (MLP-ELU-LSTM → F_T)",
    "fusion": "fusion (4-head attention, GLU, LayerNorm, pooling)",
    "decoder": "maneuver GMM decoder",
}
"""How the parameter table names each top-level block of :class:`SafeCast`."""


def parameters_markdown(paper_k: Mapping[str, float]) -> str:
    """Trainable parameters per block of SafeCast and SafeCast-small at the default
    configuration, counted from the code, the totals beside the paper's (``paper_k``: thousands
    per variant)."""
    counts = {
        variant: dict(parameter_table(SafeCast(SafeCastConfig(variant=variant))))
        for variant in ("full", "small")
    }
    order = list(BLOCK_LABELS)
    blocks = sorted(
        {b for c in counts.values() for b in c if b != "total"},
        key=lambda b: (order.index(b) if b in order else len(order), b),
    )
    rows = [
        (BLOCK_LABELS.get(block, block), *(f"{c[block]:,}" if block in c else "—"
                                           for c in counts.values()))
        for block in blocks
    ]  # fmt: skip
    changes = {v: f"{c['total'] / (1000 * paper_k[v]) - 1:+.1%}" for v, c in counts.items()}
    totals = [
        f"**{c['total']:,}** (paper {paper_k[v]:g} K, "
        + changes[v].replace("%", " %").replace("-", "−")
        + ")"
        for v, c in counts.items()
    ]
    columns = ["block", "SafeCast", "SafeCast (small)"]
    table = pd.DataFrame([*rows, ("**total**", *totals)], columns=columns).set_index("block")
    return render.markdown(table, str, right=columns[1:])


def guf_markdown(runs: Mapping[str, Sequence[Mapping[str, Any]]]) -> str:
    """The learned GUF σ per module and input feature (paper Eq. GUF): ``runs`` maps a column
    label (a fold, a run) to records' ``guf`` entries (``runs.guf.guf_record``; a fold's seeds,
    averaged); the columns are the initial σ, each run's σ at its tested weights, their mean and
    its change from the start, and the μ of each module in a row of its own. Features in the
    GAT's input order (records store them sorted by name)."""

    def per_run(*keys: str) -> list[float]:
        """Each run's mean over its records of the ``guf`` entry at ``keys``."""
        return [statistics.mean(float(reduce(getitem, keys, g)) for g in gufs)
                for gufs in runs.values()]  # fmt: skip

    first = next(iter(runs.values()))[0]
    labels = list(runs)
    rows = []
    for block, entry in first.items():
        start = entry.get("sigma_init")
        known = GUF_FEATURES.get(block, ())
        for feature in sorted(entry["sigma"], key=lambda f: known.index(f) if f in known else 99):
            values = per_run(block, "sigma", feature)
            mean = statistics.mean(values)
            change = f"{100 * (mean / start - 1):+.0f} %" if start else "—"
            rows.append((block, feature, "—" if start is None else str(start),
                         *(f"{v:.3f}" for v in values), f"{mean:.3f}", change))  # fmt: skip
        mus = per_run(block, "mu")
        rows.append((block, "μ", "0", *(f"{v:+.3f}" for v in mus),
                     f"{statistics.mean(mus):+.3f}", ""))  # fmt: skip
    columns = ["module", "feature", "σ at the start", *labels, "mean", "change"]
    table = pd.DataFrame(rows, columns=columns).set_index("module")
    return render.markdown(table, str, right=columns[2:])


def gradient_markdown(records: Sequence[Mapping[str, Any]]) -> str:
    """What moves the GUF σ: for each module and feature its σ and, per record (one objective
    each: ``runs.guf.gradient_record``), the mean ``∂L/∂log σ`` over its training batches with
    its standard error. The records must be of one network: the same features with the same
    σ (a ValueError otherwise)."""
    weights = [[(g["block"], g["feature"], g["sigma"]) for g in r["rows"]] for r in records]
    if any(w != weights[0] for w in weights):
        raise ValueError(
            "the records hold other features or σ, so not one checkpoint's: "
            + ", ".join(str(r["checkpoint"]) for r in records)
        )
    rows = [
        (block, feature, f"{sigma:.4f}",
         *(f"{r['rows'][k]['mean']:+.1e} ({r['rows'][k]['sem']:.1e})" for r in records))
        for k, (block, feature, sigma) in enumerate(weights[0])
    ]  # fmt: skip
    columns = ["module", "feature", "σ",
               *(f"∂L/∂log σ, {r['objective']} (± s.e.)" for r in records)]  # fmt: skip
    table = pd.DataFrame(rows, columns=columns).set_index("module")
    batches = ", ".join(f"{r['batches']} ({r['objective']})" for r in records)
    return render.markdown(table, str, right=columns[2:]) + (
        f"\nTraining batches: {batches}, noise and dropout on. Positive = gradient descent "
        "shrinks that σ.\n"
    )


def write_results(
    results: Results, folder: Path, point_forecast: str = "mode"
) -> tuple[Path, Path]:
    """``results.json`` (every metric) and ``results.md`` in ``folder``: the dataset's own table
    (``headline``), the other errors, then safety and calibration, for the model's
    ``point_forecast``."""
    folder.mkdir(parents=True, exist_ok=True)
    as_json = folder / "results.json"
    as_json.write_text(json.dumps(results, indent=2, sort_keys=True))
    as_md = folder / "results.md"
    as_md.write_text(
        f"{headline_title(results)} on the test split; point forecast: "
        f"{POINT_FORECASTS[point_forecast]}.\n\n" + render.markdown(headline(results))
        + "\nOther errors (m; NLL in nats).\n\n" + render.markdown(other_errors(results))
        + "\nSafety and calibration on the test split (%).\n\n"
        + render.markdown(safety(results), fixed(1))
    )  # fmt: skip
    return as_json, as_md
