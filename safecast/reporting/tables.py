"""A run's ``results.md``, the parameters per block of SafeCast, and the learned GUF noise of
finished runs and what moves it."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from safecast.models.safecast import GUF_FEATURES, SafeCast, SafeCastConfig, parameter_table
from safecast.reporting import render
from safecast.reporting.headline import Results, headline, headline_title, other_errors, safety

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
    variants = {"full": "SafeCast", "small": "SafeCast (small)"}
    models = {label: SafeCast(SafeCastConfig(variant=v)) for v, label in variants.items()}
    counts = pd.DataFrame({label: dict(parameter_table(m)) for label, m in models.items()})
    blocks = [block for block in BLOCK_LABELS if block in counts.index]
    blocks += sorted(set(counts.index) - {*blocks, "total"})
    table = counts.loc[blocks].rename(BLOCK_LABELS).rename_axis("block")
    table = table.map(lambda count: "—" if pd.isna(count) else f"{int(count):,}")
    table.loc["**total**"] = [
        f"**{int(total):,}** (paper {paper_k[variant]:g} K, "
        + f"{total / (1000 * paper_k[variant]) - 1:+.1%}".replace("%", " %").replace("-", "−")
        + ")"
        for variant, total in zip(variants, counts.loc["total"], strict=True)
    ]
    return render.markdown(table, str, right=list(variants.values()))


def guf_markdown(runs: Mapping[str, Sequence[Mapping[str, Any]]]) -> str:
    """The learned GUF σ per module and input feature (paper Eq. GUF): ``runs`` maps a column
    label (a fold, a run) to records' ``guf`` entries (``runs.guf.guf_record``; a fold's seeds,
    averaged); the columns are the initial σ, each run's σ at its tested weights, their mean and
    its change from the start, and the μ of each module in a row of its own. Features in the
    GAT's input order (records store them sorted by name)."""
    flat = {label: pd.json_normalize(list(gufs)) for label, gufs in runs.items()}
    means = pd.DataFrame({label: frame.mean(numeric_only=True) for label, frame in flat.items()})
    first = next(iter(runs.values()))[0]
    rows = []
    for block, entry in first.items():
        start = entry.get("sigma_init")
        known = GUF_FEATURES.get(block, ())
        for feature in sorted(entry["sigma"], key=lambda f: known.index(f) if f in known else 99):
            values = means.loc[f"{block}.sigma.{feature}"]
            mean = values.mean()
            change = f"{100 * (mean / start - 1):+.0f} %" if start else "—"
            rows.append((block, feature, "—" if start is None else str(start),
                         *(f"{v:.3f}" for v in values), f"{mean:.3f}", change))  # fmt: skip
        mus = means.loc[f"{block}.mu"]
        rows.append((block, "μ", "0", *(f"{v:+.3f}" for v in mus), f"{mus.mean():+.3f}", ""))
    columns = ["module", "feature", "σ at the start", *runs, "mean", "change"]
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
    table = pd.DataFrame(weights[0], columns=["module", "feature", "σ"]).set_index("module")
    table["σ"] = table["σ"].map("{:.4f}".format)
    for record in records:
        cells = [f"{g['mean']:+.1e} ({g['sem']:.1e})" for g in record["rows"]]
        table[f"∂L/∂log σ, {record['objective']} (± s.e.)"] = cells
    batches = ", ".join(f"{r['batches']} ({r['objective']})" for r in records)
    return render.markdown(table, str, right=table.columns[1:]) + (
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
        + render.markdown(safety(results), render.fixed(1))
    )  # fmt: skip
    return as_json, as_md
