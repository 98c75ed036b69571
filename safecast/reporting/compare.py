"""The table of ``safecast compare``: each method's test metrics from its cells' records beside
its parameter count and inference time from the matrix's ``compare.json`` (measured by
``safecast.runs.compare.timings`` when the matrix ran), so the docs' copy is regenerated from
records like every other table."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from safecast.core.errors import ConfigError
from safecast.reporting.matrix import collect, metric_label, safety_markdown, summarise
from safecast.reporting.records import METHODS, Cell

TIMINGS = "compare.json"
"""The record of a compare matrix's parameter counts and inference times, beside matrix.json."""


def compare_markdown(
    root: Path, cells: Sequence[Cell], reference: str, timing: Mapping[str, Any]
) -> str:
    """RMSE 1–5 s and AVG (WSADE/WSFDE when scored) as mean ± std over seeds, the parameters
    and ms per 128-batch of ``timing``, constant velocity last; then the safety table."""
    done = collect(root, cells)
    names, table, cv = summarise(done, reference)
    models = timing.get("models", {})
    missing = [method for method in table if method not in models]
    if missing:
        raise ConfigError(
            f"{root / TIMINGS}: no timing for method(s) {missing}; expected one entry per "
            "finished method under 'models' (rerun `safecast compare` on this root)"
        )
    head = ["Model", *(metric_label(n) for n in names), "parameters", "ms / 128-batch"]
    lines = ["| " + " | ".join(head) + " |", "|---" + "|---:" * (len(head) - 1) + "|"]
    for method, rows in table.items():
        entry = models[method]
        values = " | ".join(rows[n].formatted() for n in names)
        lines.append(
            f"| {METHODS[method].label} | {values} | {entry['parameters']:,} "
            f"| {entry['ms_per_batch']:.1f} |"
        )
    cv_values = " | ".join(f"{cv[n]:.3f}" for n in names)
    lines.append(
        f"| Constant velocity | {cv_values} | 0 "
        f"| {timing['constant_velocity']['ms_per_batch']:.2f} |"
    )
    seeds = sorted({s for by_seed in done.values() for s in by_seed})
    lines += [
        "",
        f"Test metrics in metres, mean ± std over seeds {seeds}; time: mean of "
        f"{timing['batches']} test batches of {timing['batch_size']} after "
        f"{timing['warmup_calls']} warm-up calls of each method's first seed's selected "
        f"checkpoint, eval mode, {timing['threads']} CPU thread(s), measured when the matrix "
        "ran.",
        "",
        safety_markdown(done),
    ]
    return "\n".join(lines)
