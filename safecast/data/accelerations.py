"""The accelerations a training split's targets drive with, from which the run's RSS limits are
estimated (paper, "Data-driven RSS Parameter Examination"; ``safety.params``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from safecast.data.samples import SampleSet


def training_accelerations(
    sets: Sequence[SampleSet], split: Sequence[np.ndarray], min_speed: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """Longitudinal and lateral accelerations (m/s²) of every observed row of the training
    split's target vehicles (split code 0 in ``split``, one label array per sample set).

    Road-frame data (highway datasets) take the ``y``/``x`` components; world-frame data (sample
    sets with a heading, ApolloScape) project each row's acceleration onto its own direction of
    travel and its normal, skipping rows slower than ``min_speed`` (m/s) whose direction is
    undefined.
    """
    lon, lat = [], []
    for sset, labels in zip(sets, split, strict=True):
        dense = sset.dense
        vehicles = np.unique(sset.target[labels == 0])
        owner = np.repeat(np.arange(dense.length.size), dense.length)
        rows = np.nonzero(dense.valid & np.isin(owner, vehicles))[0]
        vel, acc = dense.kin[rows, 2:4], dense.kin[rows, 4:6]
        if sset.heading is None:
            lon.append(acc[:, 1])
            lat.append(acc[:, 0])
            continue
        speed = np.hypot(vel[:, 0], vel[:, 1])
        moving = speed >= min_speed
        along = vel[moving] / speed[moving, None]
        lon.append((acc[moving] * along).sum(1))
        lat.append(acc[moving, 0] * along[:, 1] - acc[moving, 1] * along[:, 0])
    return np.concatenate(lon), np.concatenate(lat)
