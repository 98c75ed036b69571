"""Torch dataset that cuts contract samples (``safecast.core.contract``) out of sample sets,
one at a time (``make_sample``) or a whole padded batch at once (``make_batch``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset

from safecast.core.contract import AgentType
from safecast.data.samples import SampleSet
from safecast.data.tracks import DenseTracks


def turn(points: np.ndarray, cos: np.ndarray | float, sin: np.ndarray | float) -> np.ndarray:
    """``points [..., 2]`` into the target frame, ``R @ p`` with ``R = [[c, -s], [s, c]]``,
    written out per element (a matrix product's rounding would depend on how many points it
    is given, so a batch would not equal its samples bit for bit); ``cos``/``sin`` broadcast
    against ``points[..., 0]``."""
    x, y = points[..., 0], points[..., 1]
    return np.stack((cos * x - sin * y, sin * x + cos * y), -1)


def make_sample(sset: SampleSet, i: int, recording: int) -> dict[str, np.ndarray]:
    """One sample in the target frame at its time t (contract.py layout): ``make_batch`` of
    the one sample, with its own agent count and without the batch axis."""
    agents = 1 + int(sset.nbr_ptr[i + 1] - sset.nbr_ptr[i])
    batch = make_batch(sset, np.array([i]), np.array([recording]), agents)
    return {key: value[0] for key, value in batch.items()}


def make_batch(
    sset: SampleSet, samples: np.ndarray, recording: np.ndarray, n_agents: int
) -> dict[str, np.ndarray]:
    """The samples ``samples`` (indices into ``sset``; ``recording`` their ``meta`` recording
    codes) in their target frames, stacked and padded to ``n_agents`` agents as
    ``contract.collate`` pads them, with one array operation per field for the whole batch."""
    cfg, dense = sset.config, sset.dense
    veh, t = sset.target[samples].astype(np.int64), sset.frame[samples].astype(np.int64)
    start, count = sset.nbr_ptr[samples], sset.nbr_ptr[samples + 1] - sset.nbr_ptr[samples]
    if count.size and int(count.max()) >= n_agents:
        most = int(count.max())
        raise ValueError(f"n_agents={n_agents} cannot hold a sample with {most} neighbours")
    slot = np.arange(n_agents - 1)
    present = np.concatenate((np.ones((len(samples), 1), bool), slot < count[:, None]), 1)
    nbr = (
        sset.nbr[np.minimum(start[:, None] + slot, sset.nbr.size - 1)]
        if sset.nbr.size
        else np.zeros((len(samples), n_agents - 1), np.int64)
    )
    agents = np.where(present, np.concatenate((veh[:, None], nbr), 1), 0)
    hist_frames = t[:, None] + cfg.step * np.arange(1 - cfg.hist_len, 1)
    fut_frames = t[:, None] + cfg.step * np.arange(1, cfg.fut_len + 1)

    rows, ok = dense.rows(agents[:, None, :], hist_frames[:, :, None])
    ok &= present[:, None]
    origin = dense.pos[dense.rows(veh, t)[0]]
    angle = np.zeros(len(samples)) if sset.heading is None else sset.heading[samples]
    angle = angle.astype(np.float64)
    kin = dense.kin[rows].reshape(*rows.shape, 3, 2)
    kin[..., 0, :] -= origin.astype(np.float32)[:, None, None]
    cos, sin = np.cos(angle)[:, None, None], np.sin(angle)[:, None, None]
    turned = angle != 0
    if turned.any():
        c32 = cos[turned, ..., None].astype(np.float32)
        s32 = sin[turned, ..., None].astype(np.float32)
        kin[turned] = turn(kin[turned], c32, s32)
    hist = kin.reshape(*rows.shape, 6)
    hist[~ok] = 0.0

    a_rows, a_ok = dense.rows(agents[:, None, :], fut_frames[:, :, None])
    a_ok &= present[:, None]
    agents_fut = turn(dense.pos[a_rows] - origin[:, None, None], cos, sin)
    agents_fut[~a_ok] = 0.0
    return {
        "hist": hist.astype(np.float32),
        "hist_mask": ok,
        "lane": np.where(ok, dense.lane[rows], -1).astype(np.int64),
        "agents_fut": agents_fut.astype(np.float32),
        "agents_fut_mask": a_ok,
        "agent_type": np.where(present, dense.vehicle_type[agents], AgentType.PAD).astype(
            dense.vehicle_type.dtype
        ),
        "agent_size": np.where(present[..., None], dense.vehicle_size[agents], 0.0).astype(
            dense.vehicle_size.dtype
        ),
        "fut": agents_fut[:, :, 0].astype(np.float32),
        "fut_mask": a_ok[:, :, 0].copy(),
        "lat_maneuver": sset.lat[samples].astype(np.int64),
        "lon_maneuver": sset.lon[samples].astype(np.int64),
        "origin": origin.astype(np.float64),
        "heading": angle,
        "meta": np.stack((recording, dense.vehicle_id[veh], t), 1).astype(np.int64),
    }


def passthrough(batch: dict[str, Tensor]) -> dict[str, Tensor]:
    """The ``collate_fn`` of every batching DataLoader over a ``TrajectoryDataset``: its
    ``__getitems__`` already returns the padded batch (a mapping, not the list of samples that
    ``contract.collate`` takes)."""
    if not isinstance(batch, dict):
        kind = type(batch).__name__
        raise TypeError(f"passthrough takes TrajectoryDataset.__getitems__'s batch, got a {kind}")
    return batch


ROW_ARRAYS = ("valid", "pos", "kin", "lane")
"""The per-dense-row arrays of ``DenseTracks``."""


def share_rows(merged: SampleSet, sets: Sequence[SampleSet]) -> list[SampleSet]:
    """``sets`` with their per-row arrays (``valid``, ``pos``, ``kin``, ``lane``) replaced by
    views into ``merged = merge_sets(sets)``, so that the two hold one copy of the rows."""
    bounds = np.cumsum([0] + [s.dense.valid.size for s in sets])
    shared = []
    for sset, lo, hi in zip(sets, bounds[:-1], bounds[1:], strict=True):
        rows = {name: getattr(merged.dense, name)[lo:hi] for name in ROW_ARRAYS}
        shared.append(replace(sset, dense=replace(sset.dense, **rows)))
    return shared


def merge_sets(sets: Sequence[SampleSet]) -> SampleSet:
    """One sample set holding every sample of ``sets`` in order (vehicle, dense-row and
    neighbour indices offset), so that ``make_batch`` builds a batch drawn from many recordings
    in one pass. The sets must share their window (history, future and step)."""
    if not sets:
        raise ValueError("merge_sets needs at least one sample set")
    windows = {(s.config.hist_len, s.config.fut_len, s.config.step) for s in sets}
    if len(windows) > 1:
        raise ValueError(f"sample sets with different windows cannot be merged: {windows}")
    denses = [s.dense for s in sets]
    vehicles = np.cumsum([0] + [d.vehicle_id.size for d in denses])
    rows = np.cumsum([0] + [d.valid.size for d in denses])
    ptr, nbr, edges = [], [], 0
    for sset, base in zip(sets, vehicles, strict=False):
        p = sset.nbr_ptr
        ptr.append(p[:-1] - p[0] + edges)
        nbr.append(sset.nbr[p[0] : p[-1]].astype(np.int64) + base)
        edges += int(p[-1] - p[0])
    ptr.append(np.array([edges]))
    index = np.int32 if vehicles[-1] < np.iinfo(np.int32).max else np.int64

    def joined(get: Callable[[DenseTracks], np.ndarray]) -> np.ndarray:
        return np.concatenate([get(d) for d in denses])

    dense = replace(
        denses[0],
        name="+".join(d.name for d in denses),
        vehicle_id=joined(lambda d: d.vehicle_id),
        vehicle_type=joined(lambda d: d.vehicle_type),
        vehicle_size=joined(lambda d: d.vehicle_size),
        start=np.concatenate([d.start + r for d, r in zip(denses, rows, strict=False)]),
        first=joined(lambda d: d.first),
        length=joined(lambda d: d.length),
        valid=joined(lambda d: d.valid),
        pos=joined(lambda d: d.pos),
        kin=joined(lambda d: d.kin),
        lane=joined(lambda d: d.lane),
    )
    headings = [np.zeros(len(s)) if s.heading is None else s.heading for s in sets]
    return SampleSet(
        dense=dense,
        config=sets[0].config,
        target=np.concatenate([s.target + v for s, v in zip(sets, vehicles, strict=False)]),
        frame=np.concatenate([s.frame for s in sets]),
        lat=np.concatenate([s.lat for s in sets]),
        lon=np.concatenate([s.lon for s in sets]),
        nbr_ptr=np.concatenate(ptr).astype(np.int64),
        nbr=np.concatenate(nbr).astype(index),
        heading=None if all(s.heading is None for s in sets) else np.concatenate(headings),
    )


class TrajectoryDataset(Dataset):
    """The samples of several recordings selected by per-recording index arrays, held as one
    merged sample set: ``merged`` is ``merge_sets(sets)`` (built here when not given; a data
    module merges once for all its splits), so that a pickled dataset (a spawned loader
    worker's) carries one copy of the rows. Batching loaders take ``collate_fn=passthrough``."""

    def __init__(
        self,
        sets: Sequence[SampleSet],
        indices: Sequence[np.ndarray],
        merged: SampleSet | None = None,
    ) -> None:
        if len(sets) != len(indices):
            raise ValueError("one index array per sample set is required")
        self.offset = np.cumsum([0] + [len(s) for s in sets]).astype(np.int64)
        if merged is None and sets:
            merged = merge_sets(sets)
        if merged is not None and len(merged) != self.offset[-1]:
            raise ValueError(f"merged holds {len(merged)} samples, the sets {self.offset[-1]}")
        self.merged = merged
        self.recording = np.concatenate(
            [np.full(len(ix), k, np.int64) for k, ix in enumerate(indices)] or [np.zeros(0, int)]
        )
        self.local = np.concatenate([np.asarray(ix, np.int64) for ix in indices] or [[]])

    def __len__(self) -> int:
        return int(self.local.size)

    def _merged(self) -> SampleSet:
        if self.merged is None:
            raise IndexError("the dataset has no samples")
        return self.merged

    def agent_counts(self) -> np.ndarray:
        """Agents (target + neighbours) of every sample, without building the samples."""
        if self.merged is None:
            return np.zeros(0, np.int64)
        return self._agents(self.offset[self.recording] + self.local)

    def frames(self) -> np.ndarray:
        """The frame of every sample's last observed step (``meta[:, 2]``), without building
        the samples."""
        if self.merged is None:
            return np.zeros(0, np.int64)
        return self.merged.frame[self.offset[self.recording] + self.local].astype(np.int64)

    def _agents(self, samples: np.ndarray) -> np.ndarray:
        """Agents of the merged set's ``samples``."""
        ptr = self._merged().nbr_ptr
        return 1 + ptr[samples + 1] - ptr[samples]

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        k = int(self.recording[i])
        return make_sample(self._merged(), int(self.offset[k] + self.local[i]), k)

    def __getitems__(self, indices: Sequence[int]) -> dict[str, Tensor]:
        """The batch ``contract.collate([self[i] for i in indices])``, built by ``make_batch``
        (the DataLoader calls this for a list of indices)."""
        merged = self._merged()
        index = np.asarray(indices, np.int64)
        recording = self.recording[index]
        samples = self.offset[recording] + self.local[index]
        n_agents = int(self._agents(samples).max())
        batch = make_batch(merged, samples, recording, n_agents)
        return {key: torch.from_numpy(value) for key, value in batch.items()}
