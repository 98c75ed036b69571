"""Whether one option changes an ablation's verdicts: the paired verdicts of a matrix beside
those of a second matrix that differs from it by that option alone: given on its command (e.g.
``--model.net.config.cv_anchor false``; the table names the options whose recorded values differ
between the two matrices' reference cells), or in its methods, named with a suffix (``D`` and
``G`` beside ``D_no_anchor`` and ``G_no_anchor``).

Each method is judged against the reference inside its own matrix, on the folds where all four
cells (the method and the reference, in both matrices) finished, as
:func:`matrix_tables.kfold_verdicts` judges them: Δ of the means, worse pairs, the paired t-test's
p, and "worse", "better" or "within noise" (:meth:`matrix_tables.Paired.verdict`). The verdict
changes when those words differ.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import pandas as pd

from safecast.reporting import render
from safecast.reporting.frame import Finished
from safecast.reporting.matrix_tables import against, averaged, cell_values, metric_label, paired
from safecast.reporting.records import METHODS


def _value(value: object) -> str:
    return json.dumps(value) if not isinstance(value, str) else value


def option_difference(base: Sequence[Finished], variant: Sequence[Finished], reference: str,
                      twin: str) -> str:  # fmt: skip
    """The options whose recorded value (``fingerprint`` of ``results.json``) differs between
    the reference's cells of ``base`` and ``variant`` (each a matrix's finished cells with their
    records) on the first fold both finished (the first seed both ran there, else each side's
    first seed), as typed (``--model.net.config.cv_anchor false``); empty when none differs or none
    is recorded."""
    ours = {(c.fold, c.seed): r for c, r in base if c.method == reference}
    theirs = {(c.fold, c.seed): r for c, r in variant if c.method == twin}
    folds = {f for f, _ in ours} & {f for f, _ in theirs}
    if not folds:
        return ""
    fold = min(folds, key=lambda f: f or 0)
    my_seeds, their_seeds = ({s for f, s in side if f == fold} for side in (ours, theirs))
    shared = my_seeds & their_seeds
    mine, other = (
        (side[fold, min(shared or seeds)].get("fingerprint") or {}).get("options", {})
        for side, seeds in ((ours, my_seeds), (theirs, their_seeds))
    )
    return " ".join(f"--{k} {_value(v)}" for k, v in other.items() if k not in mine or mine[k] != v)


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
    difference = option_difference(base, variant, reference, twin)
    label = METHODS[reference].label
    twin_label = METHODS[twin].label + (f" with `{difference}`" if difference else "")
    metric = metric_label(key)
    rows = []
    methods = [m for m in ours if m != reference and m + suffix in theirs]
    for method in methods:
        sides = (ours[method], ours[reference], theirs[method + suffix], theirs[twin])
        folds = sorted(set.intersection(*map(set, sides)))
        if folds:
            with_option = against(ours, reference, folds)[method].columns()
            without = against(theirs, twin, folds)[method + suffix].columns()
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
    own = paired(theirs[twin], ours[reference], averaged(twin, reference))
    per_fold = ", ".join(
        f"{100 * (mine / own.theirs[k] - 1):+.1f} %" for k, mine in own.ours.items()
    )
    delta, pairs, p, word = own.columns()
    return (
        f"{text}{note} {twin_label} against {label} on fold(s) {', '.join(map(str, folds))}: "
        f"{delta} (per fold {per_fold}), worse on {pairs}, p {p}: {word}.\n"
    )
