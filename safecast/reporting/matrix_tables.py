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
    cells_frame,
    mean_std,
    over_folds,
    references_as_methods,
    seed_values,
)
from safecast.reporting.headline import PER_TYPE, RMSE_HORIZON
from safecast.reporting.records import METHODS, Cell, cell_results, finished_cells

ALPHA = 0.05


@dataclass
class Summary:
    """One method's values of one metric over seeds, and its paired comparison."""

    values: dict[int, float]
    delta_pct: float | None = None
    worse_seeds: int = 0
    paired_seeds: int = 0
    p_value: float | None = None

    @property
    def mean(self) -> float:
        return float(np.mean(list(self.values.values())))

    @property
    def std(self) -> float:
        values = list(self.values.values())
        return float(np.std(values, ddof=1)) if len(values) > 1 else 0.0

    def formatted(self) -> str:
        """``mean ± std`` (the mean alone for a single seed)."""
        return f"{self.mean:.3f} ± {self.std:.3f}" if len(self.values) > 1 else f"{self.mean:.3f}"

    @property
    def holds(self) -> bool:
        steady = self.worse_seeds in (0, self.paired_seeds) and self.paired_seeds > 1
        return steady and self.p_value is not None and self.p_value < ALPHA

    def verdict(self, noise: str = "within noise") -> str:
        """ "better" or "worse" where the change :attr:`holds`, else ``noise``."""
        if not self.holds:
            return noise
        return "better" if self.delta_pct is not None and self.delta_pct < 0 else "worse"


def metric_names(results: dict[str, float]) -> list[str]:
    """RMSE per horizon (in order), ``rmse_avg``, then WSADE/WSFDE when present."""
    horizons = sorted((float(m.group(1)), k) for k in results if (m := RMSE_HORIZON.match(k)))
    names = [k for _, k in horizons] + ["rmse_avg"]
    return names + [k for k in ("wsade", "wsfde") if k in results]


def cells_by_method(root: Path, cells: Sequence[Cell]) -> dict[str, dict[int, dict[str, Any]]]:
    """``{method: {seed: results.json}}`` of the finished cells."""
    done: dict[str, dict[int, dict[str, Any]]] = {}
    for cell, results in finished_cells(root, cells):
        done.setdefault(cell.method, {})[cell.seed] = results
    return done


def summarise_seeds(
    done: dict[str, dict[int, dict[str, Any]]], reference: str
) -> tuple[list[str], dict[str, dict[str, Summary]], dict[str, float]]:
    """Metric names, ``{method: {metric: Summary}}`` and the constant-velocity values."""
    if not done:
        raise ValueError("no finished cell to summarise")
    first = next(iter(next(iter(done.values())).values()))
    names = metric_names(first["model"])
    table: dict[str, dict[str, Summary]] = {}
    for method, by_seed in done.items():
        table[method] = {
            name: Summary({seed: float(r["model"][name]) for seed, r in by_seed.items()})
            for name in names
        }
    if reference in table:
        for method, rows in table.items():
            if method != reference:
                for name, summary in rows.items():
                    compare(summary, table[reference][name])
    cv = {name: float(first["constant_velocity"][name]) for name in names}
    return names, table, cv


def compare(summary: Summary, reference: Summary) -> None:
    """Fill ``summary``'s change against ``reference``: Δ of the means, how many of the shared
    keys (seeds, or folds) are worse, and the paired t-test's p."""
    seeds = sorted(set(summary.values) & set(reference.values))
    ours = np.array([summary.values[s] for s in seeds])
    theirs = np.array([reference.values[s] for s in seeds])
    if reference.mean > 0:
        summary.delta_pct = 100.0 * (summary.mean / reference.mean - 1.0)
    summary.paired_seeds = len(seeds)
    summary.worse_seeds = int((ours > theirs).sum())
    if len(seeds) > 1 and np.any(ours != theirs):
        p = float(stats.ttest_rel(ours, theirs).pvalue)
        summary.p_value = p if math.isfinite(p) else None


def p_text(value: float | None, missing: str = "n/a") -> str:
    """A p-value as tabled: three decimals, or "< 0.001" (``missing`` when there is none)."""
    if value is None:
        return missing
    return "< 0.001" if value < 0.001 else f"{value:.3f}"


def primary_metric(metrics: Collection[str]) -> str:
    """The metric a matrix is judged by: WSADE where it was scored (ApolloScape), else RMSE
    AVG."""
    return "wsade" if "wsade" in metrics else "rmse_avg"


def metric_label(name: str) -> str:
    """Table heading of a metric: the horizon in seconds, AVG, WSADE or WSFDE."""
    match = RMSE_HORIZON.match(name)
    if match:
        return f"{float(match.group(1)):g}"
    return {"rmse_avg": "AVG", "wsade": "WSADE", "wsfde": "WSFDE"}[name]


def seed_markdown(
    names: list[str], table: dict[str, dict[str, Summary]], cv: dict[str, float], reference: str
) -> str:
    """Paper layout: one row per horizon (and AVG, WSADE/WSFDE), one column per method with
    ``mean ± std (Δ% vs reference)``, constant velocity last; then the paired verdict on AVG."""
    methods = list(table)
    ref_label = METHODS[reference].label
    rows = []
    for name in names:
        cells = []
        for method in methods:
            s = table[method][name]
            delta = "" if s.delta_pct is None else f" ({s.delta_pct:+.1f} %)"
            cells.append(f"{s.formatted()}{delta}")
        ref_mean = table[reference][name].mean if reference in table else None
        cv_delta = "" if not ref_mean else f" ({100 * (cv[name] / ref_mean - 1):+.1f} %)"
        rows.append((metric_label(name), *cells, f"{cv[name]:.3f}{cv_delta}"))
    key = primary_metric(names)
    verdict = []
    for method in methods:
        s = table[method][key]
        if s.p_value is None and s.delta_pct is None:
            verdict.append("reference")
        else:
            p = p_text(s.p_value)
            relation = p if p.startswith("<") else f"= {p}"
            word = s.verdict("within seed noise")
            verdict.append(f"worse in {s.worse_seeds}/{s.paired_seeds} seeds, p {relation}: {word}")
    rows.append((f"vs {ref_label} (AVG, paired)", *verdict, ""))
    columns = ["Horizon (s)", *(METHODS[m].label for m in methods), "Constant velocity"]
    lines = [render.markdown(pd.DataFrame(rows, columns=columns).set_index(columns[0]), str,
                             right=columns[1:])]  # fmt: skip
    seeds = sorted({seed for rows in table.values() for seed in rows[key].values})
    lines.append(
        f"Test metrics in metres, mean ± std over seeds {seeds}; in brackets the change of the "
        f"mean against {ref_label} (positive = worse). A difference holds when every seed moves "
        f"the same way and a paired t-test over seeds gives p < {ALPHA}; otherwise it is within "
        "seed noise."
    )
    return "\n".join(lines) + "\n"


SAFETY = (
    ("rss_violation", "RSS violations, forecast (%)"),
    ("collision", "collisions, forecast (%)"),
)
"""The safety columns of a matrix table (fractions of future steps, shown in %)."""


def seed_safety_markdown(done: dict[str, dict[int, dict[str, Any]]]) -> str:
    """Safety per method (mean ± std over seeds, %) with constant velocity last, and the RSS
    limits every row was scored with (each cell's ``scoring_rss``: its run's, estimated from
    the training split unless the method keeps its own, e.g. ``fixed_rss``)."""
    rows = [
        (METHODS[method].label, *(
            Summary({s: 100 * float(r["model"].get(key, math.nan)) for s, r in by_seed.items()})
            .formatted() for key, _ in SAFETY))
        for method, by_seed in done.items()
    ]  # fmt: skip
    first = next(iter(next(iter(done.values())).values()))
    cv = first["constant_velocity"]
    rows.append(
        ("Constant velocity", *(f"{100 * float(cv.get(k, math.nan)):.3f}" for k, _ in SAFETY))
    )
    columns = ["Model", *(label for _, label in SAFETY)]
    table = render.markdown(
        pd.DataFrame(rows, columns=columns).set_index("Model"), str, right=columns[1:]
    )
    per_fold: dict[Any, set[str]] = {}
    for by_seed in done.values():
        for r in by_seed.values():
            per_fold.setdefault(r.get("fold"), set()).add(
                json.dumps(r.get("scoring_rss"), sort_keys=True)
            )
    limits = set().union(*per_fold.values())
    if limits == {"null"}:
        note = "RSS limits: not recorded by these cells (written before the limits were)."
    elif len(limits) == 1:
        values = json.loads(limits.pop())
        listed = ", ".join(f"{k} {v:g}" for k, v in values.items())
        note = f"Every row is scored with the same RSS limits, the data's: {listed}."
    elif all(len(fold) == 1 for fold in per_fold.values()):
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
    return table + "\n" + note + "\n"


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


def plot(path: Path, names: list[str], table: dict[str, dict[str, Summary]], cv: dict[str, float]):
    """RMSE vs horizon per method with ±1 std error bars over seeds, CV dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    horizons = [n for n in names if RMSE_HORIZON.match(n)]
    x = [float(metric_label(n)) for n in horizons]
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    for method, rows in table.items():
        ax.errorbar(
            x, [rows[n].mean for n in horizons], yerr=[rows[n].std for n in horizons],
            label=METHODS[method].label, capsize=3, marker="o", markersize=3,
        )  # fmt: skip
    ax.plot(x, [cv[n] for n in horizons], "k--", label="Constant velocity")
    ax.set_xlabel("horizon (s)")
    ax.set_ylabel("RMSE (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_summary(root: Path, cells: Sequence[Cell], reference: str, stem: str) -> Path:
    """``<root>/<stem>.md`` and ``.png`` from the finished cells; returns the .md."""
    names, table, cv = summarise_seeds(cells_by_method(root, cells), reference)
    done = cells_by_method(root, cells)
    text = seed_markdown(names, table, cv, reference) + "\n" + seed_safety_markdown(done)
    text += code_note([r for by_seed in done.values() for r in by_seed.values()])
    failed = [
        f"- {c.name}: {r.get('error')}"
        for c in cells
        if (r := cell_results(root, c)) is not None and r.get("status") == "failed"
    ]
    if failed:
        text += "\nFailed cells (rerun the command to retry them):\n" + "\n".join(failed) + "\n"
    (root / f"{stem}.md").write_text(text)
    plot(root / f"{stem}.png", names, table, cv)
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
    spread = {name: over_folds(frame, name).reindex(order) for name in names}
    table = pd.DataFrame(
        {_kfold_label(n): [mean_std(r.mean, r.std) for r in spread[n].itertuples()] for n in names},
        index=pd.Index([{**METHOD_LABELS, **KFOLD_REFERENCES}[k] for k in order], name="Model"),
    )
    shown = spread[names[0]].folds.astype(int)
    table["folds"] = [
        str(n) if n == planned[k] else f"{n} of {planned[k]}" for k, n in shown.items()
    ]
    seeds = sorted({c.seed for c, _ in done})
    lines = [
        render.markdown(table, str, right=table.columns),
        "Mean ± std over folds (k-fold by recording, by vehicle with data.fold_by vehicle, or "
        f"by scenario group with data.fold_by group; "
        f"seeds {seeds} averaged inside each fold); "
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
    if name in ("ade", "fde"):
        return name.upper()
    if name.startswith(("ade_", "fde_")):
        return f"{name[:3].upper()} {name[4:]}"
    if RMSE_HORIZON.match(name):
        return f"RMSE {metric_label(name)} s"
    return metric_label(name)


def kfold_verdicts(root: Path, cells: Sequence[Cell], reference: str) -> str:
    """The paired verdict of each method of a k-fold matrix against ``reference`` on WSADE (or
    RMSE AVG): Δ of the mean, how many pairs are worse, the paired t-test's p. Pairs are (fold,
    seed) over the seeds both ran, else folds (each side's mean over its seeds: e.g. an
    ensemble's one cell against its members' seeds; :func:`paired`); a difference holds as in
    :class:`Summary` (every pair the same way, p < 0.05)."""
    key, values = fold_seed_values(root, cells)
    if reference not in values:
        return ""
    rows = []
    for method, folds in values.items():
        summary, _, by = paired_summary(folds, values[reference], averaged(method, reference))
        if method == reference:
            rows.append((METHODS[method].label, f"{summary.mean:.3f}", "", "", "", "", "reference"))
            continue
        delta = "" if summary.delta_pct is None else f"{summary.delta_pct:+.1f} %"
        pairs = f"{summary.worse_seeds}/{summary.paired_seeds}"
        rows.append((METHODS[method].label, f"{summary.mean:.3f}", delta, pairs,
                     p_text(summary.p_value), by, summary.verdict()))  # fmt: skip
    columns = ["Method", "mean", "Δ", "worse pairs", "p", "pairs", "verdict"]
    table = pd.DataFrame(rows, columns=columns).set_index("Method")
    heading = f"\nPaired against {METHODS[reference].label} ({metric_label(key)}):\n\n"
    return heading + render.markdown(table, str, right=columns[1:5])


def fold_seed_values(
    root: Path, cells: Sequence[Cell]
) -> tuple[str, dict[str, dict[int, dict[int, float]]]]:
    """The primary metric (:func:`primary_metric`) and its value in every finished cell of a
    k-fold matrix, ``{method: {fold: {seed: value}}}`` (empty when none finished)."""
    return cell_values(finished_cells(root, cells))


def cell_values(
    done: Sequence[tuple[Cell, dict[str, Any]]], key: str | None = None
) -> tuple[str, dict[str, dict[int, dict[int, float]]]]:
    """:func:`fold_seed_values` of finished cells ``done``, each with its record; ``key`` names
    another metric than the primary one."""
    if key is None:
        key = primary_metric(done[0][1]["model"]) if done else "rmse_avg"
    return key, seed_values(cells_frame(done), key)


def paired_summary(
    ours: dict[int, dict[int, float]], theirs: dict[int, dict[int, float]], average: bool = False
) -> tuple[Summary, Summary, str]:
    """``ours`` compared with ``theirs`` (``{fold: {seed: value}}`` each) over their pairs
    (:func:`paired`): our :class:`Summary` with its change filled in, theirs, and how they
    pair."""
    mine, reference, by = paired(ours, theirs, average)
    summary, against = Summary(mine), Summary(reference)
    compare(summary, against)
    return summary, against, by


def paired(
    ours: dict[int, dict[int, float]], theirs: dict[int, dict[int, float]], average: bool = False
) -> tuple[dict[int, float], dict[int, float], str]:
    """Paired values keyed alike: by (fold, seed) over the seeds both sides ran in each common
    fold, when they share one in every such fold; else, or with ``average`` (one side an
    ensemble of the other's seeds, :func:`averaged`), by fold with each side's mean over its
    seeds."""
    folds = sorted(set(ours) & set(theirs))
    common = {f: sorted(set(ours[f]) & set(theirs[f])) for f in folds}
    if not average and all(common.values()):
        keys = [(f, s) for f in folds for s in common[f]]
        same = all(set(ours[f]) == set(theirs[f]) for f in folds)
        return ({f * 1000 + s: ours[f][s] for f, s in keys},
                {f * 1000 + s: theirs[f][s] for f, s in keys},
                "fold × seed" if same else "fold × common seed")  # fmt: skip
    return ({f: float(np.mean(list(ours[f].values()))) for f in folds},
            {f: float(np.mean(list(theirs[f].values()))) for f in folds},
            "fold (seeds averaged)")  # fmt: skip


def paired_interval(
    ours: dict[int, float], theirs: dict[int, float], confidence: float = 0.95
) -> tuple[float, float] | None:
    """The ``confidence`` interval of the paired change (ours − theirs, paired by key: the
    paired t-test's, ``scipy.stats.ttest_rel``), in per cent of ``theirs``' mean; None under
    two pairs."""
    keys = sorted(set(ours) & set(theirs))
    if len(keys) < 2:
        return None
    a, b = np.array([ours[k] for k in keys]), np.array([theirs[k] for k in keys])
    low, high = stats.ttest_rel(a, b).confidence_interval(confidence_level=confidence)
    scale = 100 / b.mean()
    return float(low) * scale, float(high) * scale


def averaged(*methods: str) -> bool:
    """Whether a pairing of ``methods`` averages seeds (:func:`paired`): one is an ensemble,
    whose one cell per fold averages the other's seeds."""
    return any(METHODS[m].ensemble for m in methods)
