"""Aggregate tables of an experiment matrix: mean ± std over seeds, change against the reference
method, and whether that change holds across seeds (paired by seed).

A difference holds (and the verdict says "better" or "worse") when every seed moves the same
way *and* a two-sided paired t-test over seeds (``scipy.stats.ttest_rel``) gives p < 0.05; with
3 seeds only a large, steady difference passes; otherwise it is "within seed noise". RMSE and
every other metric here are errors: lower is better, a positive Δ is worse.
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from safecast.reporting import render
from safecast.reporting.frame import (
    Finished,
    cells_frame,
    references_as_methods,
    seed_values,
    spread,
    spread_table,
)
from safecast.reporting.headline import PER_TYPE, RMSE_HORIZON, SAFETY, rmse_columns
from safecast.reporting.records import METHODS, Cell, cell_results, finished_cells

ALPHA = 0.05
CONFIDENCE = 0.95
"""The confidence of the paired change's interval (:meth:`Paired.interval`)."""


@dataclass(frozen=True)
class Paired:
    """A method's values of one metric and the reference's, keyed alike (:func:`paired`): the
    change of the means, how many pairs are worse, the paired t-test's p and the verdict."""

    ours: dict[int, float]
    theirs: dict[int, float]
    by: str = "—"

    def _arrays(self) -> tuple[np.ndarray, np.ndarray]:
        keys = sorted(self.ours)
        return np.array([self.ours[k] for k in keys]), np.array([self.theirs[k] for k in keys])

    @property
    def pairs(self) -> int:
        return len(self.ours)

    @property
    def mean(self) -> float:
        return float(np.mean(list(self.ours.values())))

    @property
    def delta_pct(self) -> float | None:
        """The change of our mean against theirs, in per cent (None unless theirs is > 0)."""
        base = float(np.mean(list(self.theirs.values()))) if self.theirs else 0.0
        return 100.0 * (self.mean / base - 1.0) if base > 0 else None

    @property
    def worse(self) -> int:
        ours, theirs = self._arrays()
        return int((ours > theirs).sum())

    @property
    def p_value(self) -> float | None:
        ours, theirs = self._arrays()
        if len(ours) < 2 or not np.any(ours != theirs):
            return None
        p = float(stats.ttest_rel(ours, theirs).pvalue)
        return p if math.isfinite(p) else None

    def interval(self, confidence: float = CONFIDENCE) -> tuple[float, float] | None:
        """The ``confidence`` interval of the paired change (ours − theirs: the paired t-test's,
        ``scipy.stats.ttest_rel``), in per cent of theirs' mean; None under two pairs."""
        ours, theirs = self._arrays()
        if len(ours) < 2:
            return None
        low, high = stats.ttest_rel(ours, theirs).confidence_interval(confidence_level=confidence)
        scale = 100 / theirs.mean()
        return float(low) * scale, float(high) * scale

    @property
    def holds(self) -> bool:
        """Every pair moves the same way and p < :data:`ALPHA` (so there are two pairs or more)."""
        return self.worse in (0, self.pairs) and self.p_value is not None and self.p_value < ALPHA

    def verdict(self, noise: str = "within noise") -> str:
        """ "better" or "worse" where the change :attr:`holds`, else ``noise``."""
        if not self.holds:
            return noise
        return "better" if self.delta_pct is not None and self.delta_pct < 0 else "worse"

    def columns(self) -> list[str]:
        """Δ, worse pairs, p and the verdict, as the verdict tables print them."""
        delta = "" if self.delta_pct is None else f"{self.delta_pct:+.1f} %"
        return [delta, f"{self.worse}/{self.pairs}", p_text(self.p_value), self.verdict()]


def metric_names(results: dict[str, float]) -> list[str]:
    """RMSE per horizon (in order), ``rmse_avg``, then WSADE/WSFDE when present."""
    return [*rmse_columns(results), *(k for k in ("wsade", "wsfde") if k in results)]


def p_text(value: float | None, missing: str = "n/a") -> str:
    """A p-value as tabled: three decimals, or "< 0.001" (``missing`` when there is none)."""
    if value is None:
        return missing
    return "< 0.001" if value < 0.001 else f"{value:.3f}"


def paper_change(rmse: dict[str, Sequence[float]], method: str, reference: str) -> float:
    """The paper's change of ``method`` against ``reference`` in per cent, on the mean of its
    tabled RMSEs over the horizons."""
    return 100 * (sum(rmse[method]) / sum(rmse[reference]) - 1)


def primary_metric(metrics: Collection[str]) -> str:
    """The metric a matrix is judged by: WSADE where it was scored (ApolloScape), else RMSE
    AVG."""
    return "wsade" if "wsade" in metrics else "rmse_avg"


def metric_label(name: str) -> str:
    """Table heading of a metric: the horizon in seconds, AVG, WSADE or WSFDE."""
    if match := RMSE_HORIZON.match(name):
        return f"{float(match.group(1)):g}"
    return {"rmse_avg": "AVG", "wsade": "WSADE", "wsfde": "WSFDE"}[name]


def seed_markdown(done: Sequence[Finished], reference: str) -> str:
    """Paper layout of the finished cells ``done`` of a matrix over seeds: one row per horizon
    (and AVG, WSADE/WSFDE), one column per method with ``mean ± std (Δ% vs reference)``,
    constant velocity last; then the paired verdict on the primary metric."""
    if not done:
        raise ValueError("no finished cell to summarise")
    frame, first = cells_frame(done), done[0][1]
    names, cv = metric_names(first["model"]), first["constant_velocity"]
    methods = list(dict.fromkeys(frame.method))
    ref_label = METHODS[reference].label
    rows = []
    for name in names:
        spreads = spread(frame, name, by="seed").reindex(methods)
        base = spreads["mean"].get(reference, 0.0)
        change = (100 * (spreads["mean"] / base - 1)).map(" ({:+.1f} %)".format)
        cells = spreads.text + change.where((spreads.index != reference) & (base > 0), "")
        cv_delta = f" ({100 * (cv[name] / base - 1):+.1f} %)" if base > 0 else ""
        rows.append((metric_label(name), *cells, f"{cv[name]:.3f}{cv_delta}"))
    compared = against(seed_values(frame, primary_metric(names)), reference)
    verdict = [
        _seed_verdict(compared[m]) if m in compared and m != reference else "reference"
        for m in methods
    ]
    rows.append((f"vs {ref_label} (AVG, paired)", *verdict, ""))
    columns = ["Horizon (s)", *(METHODS[m].label for m in methods), "Constant velocity"]
    table = pd.DataFrame(rows, columns=columns).set_index(columns[0])
    return render.markdown(table, str, right=columns[1:]) + (
        f"\nTest metrics in metres, mean ± std over seeds {sorted(set(frame.seed))}; in brackets "
        f"the change of the mean against {ref_label} (positive = worse). A difference holds when "
        f"every seed moves the same way and a paired t-test over seeds gives p < {ALPHA}; "
        "otherwise it is within seed noise.\n"
    )


def _seed_verdict(compared: Paired) -> str:
    """A method's paired verdict against the reference in the seed table."""
    p = p_text(compared.p_value)
    relation = p if p.startswith("<") else f"= {p}"
    word = compared.verdict("within seed noise")
    return f"worse in {compared.worse}/{compared.pairs} seeds, p {relation}: {word}"


SAFETY_COLUMNS = ("rss_violation", "collision")
"""The safety columns of a matrix table (fractions of future steps, shown in %)."""


def seed_safety_markdown(done: Sequence[Finished]) -> str:
    """Safety per method (mean ± std over seeds, %) with constant velocity last, and the RSS
    limits every row was scored with (each cell's ``scoring_rss``: its run's, estimated from
    the training split unless the method keeps its own, e.g. ``fixed_rss``)."""
    frame = cells_frame(done)
    table = spread_table(frame.assign(value=100 * frame.value), SAFETY_COLUMNS, by="seed")
    cv = done[0][1]["constant_velocity"]
    table.loc["constant_velocity"] = [f"{100 * cv.get(k, math.nan):.3f}" for k in SAFETY_COLUMNS]
    labels = {**METHOD_LABELS, "constant_velocity": "Constant velocity"}
    table = table.rename(index=labels, columns=lambda k: f"{SAFETY[k]} (%)").rename_axis("Model")
    scored = {(r.get("fold"), json.dumps(r.get("scoring_rss"), sort_keys=True)) for _, r in done}
    limits = {limit for _, limit in scored}
    if limits == {"null"}:
        note = "RSS limits: not recorded by these cells (written before the limits were)."
    elif len(limits) == 1:
        listed = ", ".join(f"{k} {v:g}" for k, v in json.loads(limits.pop()).items())
        note = f"Every row is scored with the same RSS limits, the data's: {listed}."
    elif len(scored) == len({fold for fold, _ in scored}):  # one set of limits in each fold
        note = (
            "Every row of a fold is scored with that fold's RSS limits, estimated from its "
            "training split (the same for every method)."
        )
    else:
        note = (
            "The rows are scored with their runs' RSS limits, which differ (a method that keeps "
            "its own, e.g. the configured ones of `fixed_rss`, is scored by them): each cell's "
            "`scoring_rss` in its results.json."
        )
    return render.markdown(table, str, right=table.columns) + "\n" + note + "\n"


def code_note(records: Sequence[dict[str, Any]]) -> str:
    """A line naming the code versions the records come from when they are more than one (or
    include a tree with uncommitted changes); empty otherwise."""
    versions = {
        (c.get("commit") or f"version {c.get('version')}") + (" (dirty)" if c.get("dirty") else "")
        for r in records
        if (c := r.get("code"))
    }
    unknown = sum(1 for r in records if not r.get("code"))
    if len(versions) + bool(unknown) <= 1 and not any("dirty" in v for v in versions):
        return ""
    listed = ", ".join(sorted(versions) + ([f"{unknown} cell(s) unrecorded"] if unknown else []))
    return f"These cells come from more than one code version, or an uncommitted one: {listed}.\n"


def plot(path: Path, done: Sequence[Finished]) -> Path:
    """RMSE vs horizon per method with ±1 std error bars over seeds, CV dashed."""
    frame, cv = cells_frame(done), done[0][1]["constant_velocity"]
    horizons = [n for n in metric_names(done[0][1]["model"]) if RMSE_HORIZON.match(n)]
    spreads = pd.concat({n: spread(frame, n, by="seed") for n in horizons}, axis=1).swaplevel(
        axis=1
    )
    curves = {METHODS[m].label: (row["mean"], row["std"]) for m, row in spreads.iterrows()}
    x = [float(metric_label(n)) for n in horizons]
    return render.horizon_figure(x, curves, [cv[n] for n in horizons], path)


def write_summary(root: Path, cells: Sequence[Cell], reference: str, stem: str) -> Path:
    """``<root>/<stem>.md`` and ``.png`` from the finished cells; returns the .md."""
    done = finished_cells(root, cells)
    text = seed_markdown(done, reference) + "\n" + seed_safety_markdown(done)
    text += code_note([r for _, r in done])
    failed = [
        f"- {c.name}: {r.get('error')}"
        for c in cells
        if (r := cell_results(root, c)) is not None and r.get("status") == "failed"
    ]
    if failed:
        text += "\nFailed cells (rerun the command to retry them):\n" + "\n".join(failed) + "\n"
    (root / f"{stem}.md").write_text(text)
    plot(root / f"{stem}.png", done)
    return root / f"{stem}.md"


METHOD_LABELS = {key: method.label for key, method in METHODS.items()}
"""Each method's label in a table."""
KFOLD_REFERENCES = {
    "constant_velocity": "CV (last two points)",
    "mean_velocity": "CV (mean velocity)",
}


def kfold_markdown(root: Path, cells: Sequence[Cell]) -> str:
    """k-fold table: one row per method and per kinematic reference, each metric as mean ± std
    over folds (a fold's value is the mean over its seeds; a reference's, over every cell of the
    fold). ApolloScape-style results get WSADE, WSFDE and the per-class ADE/FDE; others RMSE per
    horizon, AVG, ADE and FDE. A row with fewer finished folds than planned says so."""
    done = finished_cells(root, cells)
    if not done:
        raise ValueError("no finished fold to summarise")
    sample = done[0][1]["model"]
    names = list(PER_TYPE) if "wsade" in sample else [*metric_names(sample), "ade", "fde"]
    frame = references_as_methods(cells_frame(done), list(KFOLD_REFERENCES))
    methods = list(dict.fromkeys(frame.method))
    order = [m for m in methods if m not in KFOLD_REFERENCES] + list(KFOLD_REFERENCES)
    planned = {c.method: len({d.fold for d in cells if d.method == c.method}) for c in cells}
    planned.update(dict.fromkeys(KFOLD_REFERENCES, max(planned.values())))
    table = spread_table(frame, names, methods=order).rename(columns=_kfold_label)
    table.index = pd.Index([{**METHOD_LABELS, **KFOLD_REFERENCES}[k] for k in order], name="Model")
    shown = spread(frame, names[0]).n.reindex(order).astype(int)
    table["folds"] = [
        str(n) if n == planned[k] else f"{n} of {planned[k]}" for k, n in shown.items()
    ]
    seeds = sorted({c.seed for c, _ in done})
    lines = [
        render.markdown(table, str, right=table.columns),
        "Mean ± std over folds (k-fold by recording, by vehicle with data.fold_by vehicle, or "
        f"by scenario group with data.fold_by group; seeds {seeds} averaged inside each fold); "
        "errors in metres, lower is better. The references are scored on the same test windows.",
    ]
    if any(shown[k] < planned[k] for k in order):
        lines.append(
            "Rows with fewer folds than planned (“k of K”) are the mean over their finished "
            "folds only, with no spread for one fold; the other folds are pending (rerun the "
            "matrix command, or its --fold_subset, to finish them)."
        )
    return "\n".join(lines) + "\n" + code_note([r for _, r in done])


def _kfold_label(name: str) -> str:
    """A k-fold table's heading of a metric: the challenge's (:data:`PER_TYPE`), or RMSE's."""
    if RMSE_HORIZON.match(name):
        return f"RMSE {metric_label(name)} s"
    return {**PER_TYPE, "ade": "ADE", "fde": "FDE"}.get(name) or metric_label(name)


def kfold_verdicts(root: Path, cells: Sequence[Cell], reference: str) -> str:
    """The paired verdict of each method of a k-fold matrix against ``reference`` on WSADE (or
    RMSE AVG): Δ of the mean, how many pairs are worse, the paired t-test's p. Pairs are (fold,
    seed) over the seeds both ran, else folds (each side's mean over its seeds: e.g. an
    ensemble's one cell against its members' seeds; :func:`paired`); a difference holds as in
    :class:`Paired` (every pair the same way, p < 0.05)."""
    key, values = cell_values(finished_cells(root, cells))
    judged = against(values, reference)
    if not judged:
        return ""
    columns = ["Method", "mean", "Δ", "worse pairs", "p", "pairs", "verdict"]
    rows = [
        (METHODS[m].label, f"{c.mean:.3f}", *c.columns()[:3], c.by, c.verdict())
        for m, c in judged.items()
    ]
    table = pd.DataFrame(rows, columns=columns).set_index("Method")
    table.loc[METHODS[reference].label, columns[2:]] = ["", "", "", "", "reference"]
    heading = f"\nPaired against {METHODS[reference].label} ({metric_label(key)}):\n\n"
    return heading + render.markdown(table, str, right=columns[1:5])


def cell_values(done: Sequence[Finished]) -> tuple[str, dict[str, dict]]:
    """The primary metric (:func:`primary_metric`) and its value in every finished cell of
    ``done`` (each with its record), ``{method: {fold: {seed: value}}}`` (empty when none
    finished)."""
    key = primary_metric(done[0][1]["model"]) if done else "rmse_avg"
    return key, seed_values(cells_frame(done), key)


def paired(
    ours: dict[int, dict[int, float]], theirs: dict[int, dict[int, float]], average: bool = False
) -> Paired:
    """``ours`` against ``theirs`` (``{fold: {seed: value}}`` each), paired by (fold, seed) over
    the seeds both sides ran in each common fold, when they share one in every such fold; else,
    or with ``average`` (one side an ensemble of the other's seeds, :func:`averaged`), by fold
    with each side's mean over its seeds."""
    folds = sorted(set(ours) & set(theirs))
    common = {f: sorted(set(ours[f]) & set(theirs[f])) for f in folds}
    if not average and all(common.values()):
        keys = [(f, s) for f in folds for s in common[f]]
        same = all(set(ours[f]) == set(theirs[f]) for f in folds)
        return Paired({f * 1000 + s: ours[f][s] for f, s in keys},
                      {f * 1000 + s: theirs[f][s] for f, s in keys},
                      "fold × seed" if same else "fold × common seed")  # fmt: skip
    return Paired({f: float(np.mean(list(ours[f].values()))) for f in folds},
                  {f: float(np.mean(list(theirs[f].values()))) for f in folds},
                  "fold (seeds averaged)")  # fmt: skip


def averaged(*methods: str) -> bool:
    """Whether a pairing of ``methods`` averages seeds (:func:`paired`): one is an ensemble,
    whose one cell per fold averages the other's seeds."""
    return any(METHODS[m].ensemble for m in methods)


def against(
    values: dict[str, dict], reference: str, folds: Collection[int] | None = None
) -> dict[str, Paired]:
    """Every method of ``values`` (``{method: {fold: {seed: value}}}``, :func:`cell_values`), the
    reference's own too, paired against ``reference`` (:func:`paired`, seeds averaged where one
    is an ensemble: :func:`averaged`), on ``folds`` only where given; empty when the reference
    has no value."""
    if reference not in values:
        return {}
    theirs = values[reference] if folds is None else {f: values[reference][f] for f in folds}
    return {m: paired(v, theirs, averaged(m, reference)) for m, v in values.items()}
