"""k-fold cross-validation by recording (a file for ApolloScape): every recording is in the
test fold of exactly one of the k folds, so k runs score every window once, on models that never
trained on its recording. With too few recordings (one NGSIM file), folds by target vehicle
(``by="vehicle"``) deal each recording's vehicles into the k test folds instead.

Inside a fold, the training recordings are split by target vehicle into training and
validation samples (``val_fraction`` of each recording's vehicles), so checkpoint selection
sees windows drawn across all training recordings rather than a handful of files.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from typing import Literal

import numpy as np

from safecast.core.errors import ConfigError
from safecast.data.samples import SampleSet, target_split


def recording_folds(names: Sequence[str], folds: int, seed: int) -> dict[str, int]:
    """Fold index per recording name: a seeded permutation of the sorted names dealt round
    robin, so fold sizes differ by at most one recording."""
    ordered = sorted(set(names))
    if len(ordered) < folds:
        raise ConfigError(
            f"data.folds = {folds} needs at least {folds} recordings; found {len(ordered)}"
        )
    order = np.random.default_rng([seed, folds]).permutation(len(ordered))
    return {ordered[i]: rank % folds for rank, i in enumerate(order)}


def vehicle_folds(vehicle_id: np.ndarray, recording: str, folds: int, seed: int) -> np.ndarray:
    """Fold index per row of ``vehicle_id``: the recording's vehicles in a seeded order dealt
    round robin (deterministic in seed, recording name and the set of ids)."""
    ids = np.unique(vehicle_id)
    if ids.size < folds:
        raise ConfigError(
            f"data.folds = {folds} by vehicle needs at least {folds} vehicles in {recording}; "
            f"found {ids.size}"
        )
    order = np.random.default_rng([seed, folds, zlib.crc32(recording.encode())]).permutation(
        ids.size
    )
    fold_of = np.empty(ids.size, np.int64)
    fold_of[order] = np.arange(ids.size) % folds
    return fold_of[np.searchsorted(ids, vehicle_id)]


def fold_split(
    sets: Sequence[SampleSet],
    folds: int,
    fold: int,
    val_fraction: float,
    seed: int,
    by: Literal["recording", "vehicle"] = "recording",
) -> list[np.ndarray]:
    """Split code per sample (0 train, 1 val, 2 test) of every set for fold ``fold``; ``by``
    is ``"recording"`` or ``"vehicle"`` (the target vehicle's fold decides; the DataModule
    checks the value)."""
    if by == "vehicle":
        return [_vehicle_fold_split(s, folds, fold, val_fraction, seed) for s in sets]
    assignment = recording_folds([s.dense.name for s in sets], folds, seed)
    labels = []
    for sset in sets:
        if assignment[sset.dense.name] == fold:
            labels.append(np.full(len(sset), 2, np.int8))
            continue
        labels.append(target_split(sset, seed, (1.0 - val_fraction, val_fraction, 0.0)))
    return labels


def _vehicle_fold_split(
    sset: SampleSet, folds: int, fold: int, val_fraction: float, seed: int
) -> np.ndarray:
    in_test = vehicle_folds(sset.dense.vehicle_id, sset.dense.name, folds, seed) == fold
    labels = target_split(sset, seed, (1 - val_fraction, val_fraction, 0))
    return np.where(in_test[sset.target], 2, labels).astype(np.int8)
