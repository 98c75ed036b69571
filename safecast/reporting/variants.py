"""Whether one option changes an ablation's verdicts: the paired verdicts of a matrix beside
those of a second matrix that differs from it by that option alone: given on its command (e.g.
``--model.model.cv_anchor false``; the table names the options of the second matrix's
``matrix.json`` that the first's lacks), or in its methods, named with a suffix (``D`` and
``G`` beside ``D_no_anchor`` and ``G_no_anchor``).

Each method is judged against the reference inside its own matrix, on the folds where all four
cells (the method and the reference, in both matrices) finished, as :func:`matrix.kfold_verdicts`
judges them: Δ of the means, worse pairs, the paired t-test's p, and "worse", "better" or
"within noise" (:meth:`matrix.Summary.verdict`). The verdict changes when those words differ.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from safecast.reporting.matrix import (
    Summary,
    fold_seed_values,
    metric_label,
    p_text,
    paired_summary,
)
from safecast.reporting.records import METHODS, Cell


def _columns(summary: Summary) -> list[str]:
    delta = "" if summary.delta_pct is None else f"{summary.delta_pct:+.1f} %"
    pairs = f"{summary.worse_seeds}/{summary.paired_seeds}"
    return [delta, pairs, p_text(summary.p_value), summary.verdict()]


MATRIX_ONLY = ("--root", "--methods", "--seeds", "--fold_subset", "--folds", "--rerun")
"""Options of a matrix's command that choose its cells, not how each cell trains."""


def _options(root: Path) -> dict[str, str]:
    """``--option value`` pairs of the command in ``root/matrix.json`` (a flag alone: "")."""
    path = root / "matrix.json"
    argv = json.loads(path.read_text()).get("argv", []) if path.is_file() else []
    options: dict[str, str] = {}
    for i, token in enumerate(argv):
        if token.startswith("--"):
            following = argv[i + 1] if i + 1 < len(argv) else ""
            options[token] = "" if following.startswith("--") else following
    return {k: v for k, v in options.items() if k not in MATRIX_ONLY}


def option_difference(base: Path, variant: Path) -> str:
    """The options of ``variant``'s command that ``base``'s lacks or sets otherwise, as typed
    (``--model.model.cv_anchor false``); empty when they train alike."""
    ours, theirs = _options(base), _options(variant)
    return " ".join(f"{k} {v}".strip() for k, v in theirs.items() if k not in ours or ours[k] != v)


def _judged(
    ours: dict[int, dict[int, float]], theirs: dict[int, dict[int, float]], folds: Sequence[int]
) -> Summary:
    """``ours`` against ``theirs`` (``{fold: {seed: value}}``) on ``folds`` only."""
    return paired_summary({f: ours[f] for f in folds}, {f: theirs[f] for f in folds})[0]


def variant_markdown(
    base: tuple[Path, Sequence[Cell]], variant: tuple[Path, Sequence[Cell]],
    reference: str, suffix: str = "",
) -> str:  # fmt: skip
    """The table of the module docstring for the matrices ``base`` and ``variant`` (each its
    root and cells), every method of ``base`` with a ``<method><suffix>`` in ``variant``; then
    the variant's reference against the base's on the folds both finished."""
    key, ours = fold_seed_values(*base)
    _, theirs = fold_seed_values(*variant)
    twin = reference + suffix
    if reference not in ours or twin not in theirs:
        return f"No fold has both {reference} and {twin} finished yet.\n"
    label, twin_label = METHODS[reference].label, METHODS[twin].label
    difference = option_difference(base[0], variant[0])
    if difference:
        twin_label += f" with `{difference}`"
    metric = metric_label(key)
    lines = [
        f"| Method | folds | Δ vs {label} | worse | p | verdict "
        f"| Δ vs {twin_label} | worse | p | verdict | verdict changes |",
        "|---|---|---:|---:|---:|---|---:|---:|---:|---|---|",
    ]
    methods = [m for m in ours if m != reference and m + suffix in theirs]
    for method in methods:
        folds = sorted(
            set(ours[method]) & set(ours[reference])
            & set(theirs[method + suffix]) & set(theirs[twin])
        )  # fmt: skip
        if not folds:
            continue
        with_option = _judged(ours[method], ours[reference], folds)
        without = _judged(theirs[method + suffix], theirs[twin], folds)
        changes = "yes" if with_option.verdict() != without.verdict() else "no"
        lines.append(
            f"| {METHODS[method].label} | {', '.join(map(str, folds))} | "
            + " | ".join([*_columns(with_option), *_columns(without), changes])
            + " |"
        )
    note = f"\n\nPaired {metric} changes; each verdict inside its own matrix, on the folds listed."
    if not methods:  # the variant ran the reference alone
        lines, note = [], f"Paired {metric} change."
    elif len(lines) == 2:
        lines = [f"No method has its four cells finished on one fold yet (with {reference})."]
    folds = sorted(set(ours[reference]) & set(theirs[twin]))
    if not folds:
        return "\n".join(lines) + note + "\n"
    own = _judged(theirs[twin], ours[reference], folds)
    per_fold = ", ".join(
        f"{100 * (theirs[twin][f][s] / ours[reference][f][s] - 1):+.1f} %"
        for f in folds
        for s in sorted(set(theirs[twin][f]) & set(ours[reference][f]))
    )
    delta, pairs, p, word = _columns(own)
    return (
        "\n".join(lines)
        + note
        + f" {twin_label} against {label} on fold(s) {', '.join(map(str, folds))}: {delta}"
        + f" (per fold {per_fold}), worse on {pairs}, p {p}: {word}.\n"
    )
