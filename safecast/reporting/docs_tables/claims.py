"""A k-fold matrix fold by fold, and the paper's claims judged from it.

``folds_markdown`` lays out the primary metric (WSADE, or RMSE AVG) of every method in every
fold, with its change against the reference in the same fold. ``claims_markdown`` sets each
claim of the paper (a method worse than the full model by the paper's table) beside the paired
change measured here and its 95 % confidence interval over the pairs (Student's t over the
paired differences, the interval of the same test as the verdicts' p), and words the verdict:

- *holds* — the difference holds as the verdicts define it (every pair worse, p < 0.05); the
  interval then says whether it is at the paper's size, smaller or larger;
- *does not hold: better* — every pair better, p < 0.05;
- *not at the paper's size* — no significant change, and the interval's upper end lies below
  the paper's change: whatever the effect is here, it is smaller than the paper's;
- *cannot be told* — the interval holds both no change and the paper's size (or there is one
  pair, or none).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from safecast.reporting import render
from safecast.reporting.frame import (
    Finished,
    cells_frame,
    references_as_methods,
    seed_values,
    values_by,
)
from safecast.reporting.matrix_tables import (
    CONFIDENCE,
    KFOLD_REFERENCES,
    METHOD_LABELS,
    RMSE_HORIZON,
    Paired,
    against,
    cell_values,
    metric_label,
    p_text,
    paper_change,
    primary_metric,
)
from safecast.reporting.records import METHODS, Cell, finished_cells

BRIEF = ("method", "claim", "paper_mean", "mean", "worse", "pairs", "verdict")
"""The columns of the brief claims table: the method, the claim, the paper's change of the mean,
the change here, the worse pairs, how they paired and the verdict."""
TEXT_COLUMNS = frozenset({"method", "claim", "pairs", "verdict"})
"""The claims table's left-aligned columns; the others are numbers."""


def _pct(value: float) -> str:
    return f"{value:+.1f} %"


def folds_markdown(root: Path, cells: Sequence[Cell], reference: str) -> str:
    """One row per method (and per kinematic reference): the primary metric in each fold (mean
    over its seeds; a reference's over every cell of the fold), in brackets its change against
    ``reference`` in that fold; the last column is the mean over the folds it finished."""
    done = finished_cells(root, cells)
    if not done:
        raise ValueError("no finished fold to lay out")
    key = primary_metric(done[0][1]["model"])
    frame = references_as_methods(cells_frame(done), list(KFOLD_REFERENCES))
    values = values_by(frame, key).reindex(columns=range(max((c.folds or 1) for c in cells)))
    text = values.map(render.fixed(3))  # "—": not run yet
    if reference in values.index:  # the change beside every other method's value
        change = 100 * (values / values.loc[reference] - 1)
        compared = change.notna() & ~values.index.isin([reference, *KFOLD_REFERENCES])[:, None]
        text = text.mask(compared, text + change.map(lambda c: f" ({_pct(c)})"))
    names = [{**METHOD_LABELS, **KFOLD_REFERENCES}[m] for m in values.index]
    table = text.set_axis(pd.Index(names, name=metric_label(key))).rename(columns="fold {}".format)
    table["mean"] = [f"{v:.3f}" for v in values.mean(axis=1)]
    return render.markdown(table, str, right=table.columns) + (
        f"\nIn brackets: the change against {METHODS[reference].label} in the same fold "
        "(positive = worse); — : not run yet.\n"
    )


def paper_markdown(spec: dict[str, Any]) -> str:
    """The paper's table of ``spec`` (``paper``: its caption, horizons and RMSE per method) as
    it prints it: one row per horizon, one column per method."""
    paper = spec["paper"]
    horizons = pd.Index([f"{h:g}" for h in paper["horizons_s"]], name="Horizon (s)")
    table = pd.DataFrame(paper["rmse"], index=horizons)
    return render.markdown(table, render.fixed(2)) + f"\nThe paper's table: {paper['table']}.\n"


def verdict(compared: Paired, bounds: tuple[float, float] | None, paper: float | None) -> str:
    """The words of the module docstring for one claim."""
    if compared.pairs == 0:
        return "not run yet"
    if bounds is None:
        return "cannot be told (one pair)"
    low, high = bounds
    worse = compared.delta_pct is not None and compared.delta_pct > 0
    if compared.holds and not worse:
        return "does not hold: better"
    if compared.holds:
        if paper is None or low <= paper <= high:
            return "holds" + ("" if paper is None else ", at the paper's size")
        return f"holds, {'smaller' if high < paper else 'larger'} than the paper's"
    if paper is not None and high < paper:
        return "not at the paper's size"
    return "cannot be told"


def horizon_changes(done: Sequence[Finished], method: str, reference: str) -> dict[str, float]:
    """The change in per cent of ``method``'s RMSE at each recorded horizon against
    ``reference``'s (``{"1": …, "2": …}`` in seconds) in the finished cells ``done`` (each with
    its record): the ratio of their means over the pairs both finished, paired as the primary
    metric is (``matrix_tables.against``)."""
    pair = [(c, r) for c, r in done if c.method in (method, reference)]
    names = set.intersection(*(set(r["model"]) for _, r in pair)) if pair else set()
    steps = sorted((m.group(1) for n in names if (m := RMSE_HORIZON.match(n))), key=float)
    frame = cells_frame(pair)
    judged = {s: against(seed_values(frame, f"rmse_{s}s"), reference).get(method) for s in steps}
    return {s: c.delta_pct for s, c in judged.items() if c is not None and c.delta_pct is not None}


def claims_markdown(spec: dict[str, Any], done: Sequence[Finished], brief: bool = False) -> str:
    """The claims table of ``spec`` judged from the finished cells ``done`` (each with its
    record; one matrix's, or several pooled by ``records.pooled_cells``): ``reference`` (the
    full model's method key), ``paper`` (``{"horizons_s": [...], "rmse": {method: [RMSE per
    horizon]}}``, the paper's table) and ``claims`` (``[{"method", "claim"}]``, a method the
    paper's table lacks has no number). Pairs are (fold, seed) over the seeds a method and the
    reference both ran, else folds (``matrix_tables.against``); the table says which.
    ``brief`` keeps the columns of :data:`BRIEF`."""
    reference = spec["reference"]
    rmse = spec["paper"]["rmse"]
    tabled = pd.DataFrame(rmse)  # the paper's RMSE: a row per horizon, a column per method
    paper_steps = 100 * (tabled.div(tabled[reference], axis=0) - 1)
    horizons = " / ".join(f"{h:g}" for h in spec["paper"]["horizons_s"])
    key, values = cell_values(done)
    judged = against(values, reference)
    folds = max((c.folds or 1 for c, _ in done), default=1)
    changes = {c["method"]: horizon_changes(done, c["method"], reference) for c in spec["claims"]}
    ours_at = " / ".join(next((list(c) for c in changes.values() if c), []))
    titles = {
        "method": "Method", "claim": "the paper's claim",
        "paper_steps": f"paper: Δ at {horizons} s", "paper_mean": "paper: Δ of the mean",
        "steps": f"here: Δ RMSE at {ours_at or '—'} s",
        "mean": f"here: Δ {metric_label(key)}", "interval": f"{CONFIDENCE:.0%} interval",
        "worse": "worse pairs", "p": "p", "pairs": "pairs", "verdict": "verdict",
    }  # fmt: skip
    rows = []
    for claim in spec["claims"]:
        method = claim["method"]
        paper = paper_change(rmse, method, reference) if method in rmse else None
        compared = judged.get(method, Paired({}, {}))
        bounds = compared.interval(CONFIDENCE)
        common = len(set(values.get(method, ())) & set(values.get(reference, ())))
        words = verdict(compared, bounds, paper)
        if 0 < common < folds:
            words += f" ({common} of {folds} folds)"
        rows.append({
            "method": METHODS[method].label, "claim": claim["claim"],
            "paper_steps": ", ".join(map(_pct, paper_steps.get(method, []))) or "—",
            "paper_mean": "—" if paper is None else _pct(paper),
            "steps": ", ".join(_pct(v) for v in changes[method].values()) or "—",
            "mean": "—" if compared.delta_pct is None else _pct(compared.delta_pct),
            "interval": "—" if bounds is None else f"{bounds[0]:+.1f} … {bounds[1]:+.1f} %",
            "worse": f"{compared.worse}/{compared.pairs}",
            "p": p_text(compared.p_value, "—"), "pairs": compared.by, "verdict": words,
        })  # fmt: skip
    keep = list(BRIEF if brief else titles)
    table = pd.DataFrame(rows, columns=keep).rename(columns=titles).set_index(titles[keep[0]])
    right = [titles[c] for c in keep[1:] if c not in TEXT_COLUMNS]
    measured = (
        "the paired change of the means over the pairs both finished"
        if brief
        else "the change of the mean RMSE per horizon, and the paired change of the means over "
        "the pairs both finished (fold × seed, or folds with each side's seeds averaged, as the "
        f"pairs column says), with its {CONFIDENCE:.0%} interval (Student's t over the paired "
        "differences)"
    )
    paper_side = "mean RMSE over its horizons" if brief else "RMSE per horizon and of their mean"
    return render.markdown(table, str, right=right) + (
        f"\nΔ: change against {METHODS[reference].label} (positive = worse). The paper's: its "
        f"table's {paper_side}; here: {measured}. "
        "Verdict: holds = worse in every pair with p < 0.05; not at the paper's size = no "
        f"significant change and the {CONFIDENCE:.0%} interval's upper end below the paper's "
        "change; cannot be told = the interval holds both no change and the paper's size.\n"
    )
