"""The table of ``safecast compare``: each method's test metrics from its cells' records beside
its parameter count and inference time from the matrix's ``compare.json`` (measured by
``safecast.runs.compare.timings`` when the matrix ran), so the docs' copy is regenerated from
records like every other table."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from safecast.core.errors import ConfigError
from safecast.reporting import render
from safecast.reporting.frame import cells_frame, spread_table
from safecast.reporting.matrix_tables import metric_label, metric_names, seed_safety_markdown
from safecast.reporting.records import (
    METHODS,
    Cell,
    commit_label,
    finished_cells,
    read_record,
    record_field,
)

RERUN = " (rerun `safecast compare` on this root)"
"""What a broken timing record's error suggests."""
TIMINGS = "compare.json"
"""The record of a compare matrix's parameter counts and inference times, beside matrix.json."""


def compare_markdown(root: Path, cells: Sequence[Cell]) -> str:
    """RMSE 1–5 s and AVG (WSADE/WSFDE when scored) as mean ± std over seeds, the parameters
    and ms per 128-batch of the timing record ``root/compare.json``, constant velocity last;
    then the safety table."""
    path = root / TIMINGS
    timing = read_record(path)

    def field(*keys: str, kind: type = float) -> Any:
        return record_field(timing, path, *keys, kind=kind, hint=RERUN)

    done = finished_cells(root, cells)
    if not done:
        raise ValueError("no finished cell to summarise")
    frame, cv = cells_frame(done), done[0][1]["constant_velocity"]
    names = metric_names(done[0][1]["model"])
    spreads = spread_table(frame, names, by="seed")
    rows = []
    for method, first in frame.groupby("method", sort=False).seed.min().items():
        seed = field("models", method, "seed", kind=int)
        if seed != first:
            raise ConfigError(
                f"{path}: field 'models.{method}.seed' is {seed}; the first finished seed of "
                f"{method} is {first}" + RERUN
            )
        params = field("models", method, "parameters", kind=int)
        ms = field("models", method, "ms_per_batch")
        rows.append((METHODS[method].label, *spreads.loc[method], f"{params:,}", f"{ms:.1f}"))
    cv_params = field("constant_velocity", "parameters", kind=int)
    cv_ms = field("constant_velocity", "ms_per_batch")
    rows.append(("Constant velocity", *(f"{cv[n]:.3f}" for n in names), f"{cv_params:,}",
                 f"{cv_ms:.2f}"))  # fmt: skip
    columns = ["Model", *(metric_label(n) for n in names), "parameters", "ms / 128-batch"]
    table = pd.DataFrame(rows, columns=columns).set_index("Model")
    return render.markdown(table, str, right=columns[1:]) + (
        f"\nTest metrics in metres, mean ± std over seeds {sorted(set(frame.seed))}; time: mean of "
        f"{field('batches', kind=int)} test batches of {field('batch_size', kind=int)} after "
        f"{field('warmup_calls', kind=int)} warm-up calls of each method's first seed's selected "
        "checkpoint, eval mode, measured when the matrix last ran: code "
        f"{commit_label(field('code', kind=dict))}, {field('machine', kind=dict).get('cpu', '?')} "
        f"with {field('threads', kind=int)} torch thread(s).\n\n{seed_safety_markdown(done)}"
    )
