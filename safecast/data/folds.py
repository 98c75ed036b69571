"""k-fold cross-validation by recording (a file for ApolloScape): every recording is in the
test fold of exactly one of the k folds, so k runs score every window once, on models that never
trained on its recording.

Inside a fold, the training recordings are split by target vehicle into training and
validation samples (``val_fraction`` of each recording's vehicles), so checkpoint selection
sees windows drawn across all training recordings rather than a handful of files.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from safecast.data.samples import SampleSet, assign_split
from safecast.errors import ConfigError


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


def fold_split(
    sets: Sequence[SampleSet], folds: int, fold: int, val_fraction: float, seed: int
) -> list[np.ndarray]:
    """Split code per sample (0 train, 1 val, 2 test) of every set for fold ``fold``."""
    assignment = recording_folds([s.dense.name for s in sets], folds, seed)
    labels = []
    for sset in sets:
        if assignment[sset.dense.name] == fold:
            labels.append(np.full(len(sset), 2, np.int8))
            continue
        fractions = (1.0 - val_fraction, val_fraction, 0.0)
        per_vehicle = assign_split(sset.dense.vehicle_id, seed, sset.dense.name, fractions)
        labels.append(per_vehicle[sset.target].astype(np.int8))
    return labels
