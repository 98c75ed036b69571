"""Whether one option changes an ablation's verdicts: the paired verdicts of a matrix beside
those of a second matrix that differs from it by that option alone: given on its command (e.g.
``--model.net.config.cv_anchor false``; the table names the options whose recorded values differ
between the two matrices' reference cells), or in its methods, named with a suffix (``D`` and
``G`` beside ``D_no_anchor`` and ``G_no_anchor``).

Each method is judged against the reference inside its own matrix, on the folds where all four
cells (the method and the reference, in both matrices) finished, as :func:`matrix.kfold_verdicts`
judges them: Δ of the means, worse pairs, the paired t-test's p, and "worse", "better" or
"within noise" (:meth:`matrix_tables.Paired.verdict`). The verdict changes when those words differ.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import pandas as pd

from safecast.reporting import render
from safecast.reporting.matrix_tables import Paired, averaged, cell_values, metric_label, paired
from safecast.reporting.records import METHODS, Cell

Finished = tuple[Cell, dict[str, Any]]
"""A finished cell and its record (:func:`records.finished_cells`)."""


def _value(value: object) -> str:
    return json.dumps(value) if not isinstance(value, str) else value


def option_difference(base: Sequence[Finished], variant: Sequence[Finished], reference: str,
                      twin: str) -> str:  # fmt: skip
    """The options whose recorded value (``fingerprint`` of ``results.json``) differs between
    the reference's cells of ``base`` and ``variant`` (each a matrix's finished cells with their
    records) on the first fold both finished (the first seed both ran there, else each side's
    first seed), as typed (``--model.net.config.cv_anchor false``); empty when none differs or none
    is recorded."""

    def recorded(done: Sequence[Finished], method: str) -> dict[int | None, dict]:
        by_fold: dict[int | None, dict[int, dict]] = {}
        for cell, record in done:
            if cell.method == method:
                by_fold.setdefault(cell.fold, {})[cell.seed] = record
        return by_fold

    ours, theirs = recorded(base, reference), recorded(variant, twin)
    folds = sorted(set(ours) & set(theirs), key=lambda f: f or 0)
    if not folds:
        return ""
    mine_seeds, their_seeds = ours[folds[0]], theirs[folds[0]]
    shared = set(mine_seeds) & set(their_seeds)
    first = mine_seeds[min(shared or mine_seeds)]
    second = their_seeds[min(shared or their_seeds)]
    mine = (first.get("fingerprint") or {}).get("options", {})
    other = (second.get("fingerprint") or {}).get("options", {})
    return " ".join(f"--{k} {_value(v)}" for k, v in other.items() if k not in mine or mine[k] != v)


def _judged(
    ours: dict[str, dict], theirs: dict[str, dict], method: str, reference: str,
    folds: Sequence[int],
) -> Paired:  # fmt: skip
    """``method`` against ``reference`` (each ``{fold: {seed: value}}``, of ``ours`` and of
    ``theirs``) on ``folds`` only, seeds averaged where one is an ensemble (:func:`paired`)."""
    mine, against = ({f: values[f] for f in folds} for values in (ours[method], theirs[reference]))
    return paired(mine, against, averaged(method, reference))


def variant_markdown(
    base: Sequence[Finished], variant: Sequence[Finished], reference: str, suffix: str = ""
) -> str:
    """The table of the module docstring for the matrices ``base`` and ``variant`` (each its
    finished cells with their records, :func:`records.finished_cells`), every method of ``base``
    with a ``<method><suffix>`` in ``variant``; then the variant's reference against the base's
    on the folds both finished."""
    key, ours = cell_values(base)
    _, theirs = cell_values(variant)
    twin = reference + suffix
    if reference not in ours or twin not in theirs:
        return f"No fold has both {reference} and {twin} finished yet.\n"
    label, twin_label = METHODS[reference].label, METHODS[twin].label
    difference = option_difference(base, variant, reference, twin)
    if difference:
        twin_label += f" with `{difference}`"
    metric = metric_label(key)
    rows = []
    methods = [m for m in ours if m != reference and m + suffix in theirs]
    for method in methods:
        folds = sorted(
            set(ours[method]) & set(ours[reference])
            & set(theirs[method + suffix]) & set(theirs[twin])
        )  # fmt: skip
        if folds:
            with_option = _judged(ours, ours, method, reference, folds).columns()
            without = _judged(theirs, theirs, method + suffix, twin, folds).columns()
            changes = "yes" if with_option[-1] != without[-1] else "no"
            rows.append([METHODS[method].label, ", ".join(map(str, folds)), *with_option,
                         *without, changes])  # fmt: skip
    heads = [f"Δ vs {label}", "worse", "p", "verdict", f"Δ vs {twin_label}", "worse", "p"]
    columns = ["Method", "folds", *heads, "verdict", "verdict changes"]
    table = pd.DataFrame(rows, columns=columns).set_index("Method")
    text = render.markdown(table, str, right=[c for c in heads if c != "verdict"]).rstrip("\n")
    note = f"\n\nPaired {metric} changes; each verdict inside its own matrix, on the folds listed."
    if not methods:  # the variant ran the reference alone
        text, note = "", f"Paired {metric} change."
    elif not rows:
        text = f"No method has its four cells finished on one fold yet (with {reference})."
    folds = sorted(set(ours[reference]) & set(theirs[twin]))
    if not folds:
        return text + note + "\n"
    own = _judged(theirs, ours, twin, reference, folds)
    per_fold = ", ".join(
        f"{100 * (mine / own.theirs[k] - 1):+.1f} %" for k, mine in own.ours.items()
    )
    delta, pairs, p, word = own.columns()
    return (
        text
        + note
        + f" {twin_label} against {label} on fold(s) {', '.join(map(str, folds))}: {delta}"
        + f" (per fold {per_fold}), worse on {pairs}, p {p}: {word}.\n"
    )
