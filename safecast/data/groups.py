"""Splits by scenario group: no scene, and no physical vehicle, on both sides of a split.

A split by target vehicle inside one recording leaks: the vehicles of a recording drive through
the same traffic waves, and a recording cut into overlapping scenarios holds some physical
vehicles twice under two ids. A *group table* (CSV with the columns ``Vehicle_ID`` and
``group``; other columns are ignored) names the group of every vehicle — scenarios that share a
physical vehicle belong to one group — and these functions assign whole groups to the splits
and to the folds of a k-fold, balancing them by a size per group (the DataModule gives its
windows). One table covers the vehicle ids
of every file it is used with.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from safecast.core.errors import ConfigError
from safecast.core.io import read_utf8
from safecast.data.errors import DataFormatError

COLUMNS = ("Vehicle_ID", "group")


def read_groups(path: str | Path) -> dict[int, int]:
    """``Vehicle_ID → group`` of the group table at ``path``."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"data.groups {path}: no such group table (CSV: Vehicle_ID,group)")
    groups: dict[int, int] = {}
    text = read_utf8(path, bom=True)  # a spreadsheet's BOM too
    reader = csv.DictReader(io.StringIO(text, newline=""))
    missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise DataFormatError(path, f"no column {', '.join(missing)}; expected {COLUMNS}", 1)
    for line, row in enumerate(reader, start=2):
        try:
            vehicle, group = int(row["Vehicle_ID"]), int(row["group"])
        except (TypeError, ValueError):
            raise DataFormatError(
                path, f"Vehicle_ID {row['Vehicle_ID']!r}, group {row['group']!r}: expected "
                "integers", line,
            ) from None  # fmt: skip
        if groups.setdefault(vehicle, group) != group:
            raise DataFormatError(path, f"Vehicle_ID {vehicle} is in two groups", line)
    if not groups:
        raise DataFormatError(path, "no rows: expected one row per vehicle")
    return groups


def group_of(vehicle_id: np.ndarray, groups: Mapping[int, int], source: str) -> np.ndarray:
    """The group of every id in ``vehicle_id``; an id the table lacks is a ``ConfigError``."""
    unknown = sorted({int(v) for v in np.unique(vehicle_id)} - set(groups))
    if unknown:
        raise ConfigError(
            f"data.groups: {len(unknown)} vehicle(s) of {source} are not in the group table "
            f"(e.g. Vehicle_ID {unknown[:5]}); the table must name every vehicle"
        )
    return np.array([groups[int(v)] for v in vehicle_id], np.int64)


def _balanced(sizes: Mapping[int, int], targets: np.ndarray, seed: int) -> dict[int, int]:
    """Each group to a bin, largest groups first (ties in a seeded order), each to the bin
    furthest below its target share of the total size."""
    names = sorted(sizes)
    order = np.random.default_rng([seed, len(names)]).permutation(len(names))
    ranked = sorted((names[i] for i in order), key=lambda g: -sizes[g])
    filled = np.zeros(len(targets))
    total = sum(sizes.values())
    assigned = {}
    for group in ranked:
        deficit = targets * total - filled
        deficit[targets == 0] = -np.inf
        chosen = int(np.argmax(deficit))
        assigned[group] = chosen
        filled[chosen] += sizes[group]
    return assigned


def group_splits(
    sizes: Mapping[int, int], seed: int, fractions: tuple[float, float, float]
) -> dict[int, int]:
    """Split code (0 train, 1 val, 2 test) per group, whole groups toward ``fractions`` of the
    total size (``sizes``: e.g. windows per group)."""
    wanted = sum(f > 0 for f in fractions)
    if len(sizes) < wanted:
        raise ConfigError(
            f"data.groups: {len(sizes)} group(s) cannot fill the {wanted} non-empty splits of "
            f"data.split_fractions {fractions}"
        )
    return _balanced(sizes, np.asarray(fractions, float), seed)


def group_folds(sizes: Mapping[int, int], folds: int, seed: int) -> dict[int, int]:
    """Fold index per group: every group in one test fold, folds balanced by size."""
    if len(sizes) < folds:
        raise ConfigError(f"data.folds = {folds} by group needs {folds} groups; found {len(sizes)}")
    return _balanced(sizes, np.full(folds, 1.0 / folds), seed)
