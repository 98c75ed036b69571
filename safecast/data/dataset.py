"""Torch dataset that cuts contract samples (``safecast.core.contract``) out of sample sets."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from torch.utils.data import Dataset

from safecast.data.samples import SampleSet


def rotation(angle: float) -> np.ndarray:
    """2x2 matrix R with p_target = R @ (p - origin)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def make_sample(sset: SampleSet, i: int, recording: int) -> dict[str, np.ndarray]:
    """One sample in the target frame at its time t (contract.py layout)."""
    cfg, dense = sset.config, sset.dense
    veh, t = int(sset.target[i]), int(sset.frame[i])
    agents = np.concatenate(([veh], sset.neighbours(i)))
    hist_frames = t + cfg.step * np.arange(1 - cfg.hist_len, 1)
    fut_frames = t + cfg.step * np.arange(1, cfg.fut_len + 1)

    rows, ok = dense.rows(agents[None, :], hist_frames[:, None])
    origin = dense.pos[dense.rows(np.array(veh), np.array(t))[0]]
    angle = 0.0 if sset.heading is None else float(sset.heading[i])
    rot = rotation(angle).astype(np.float32)
    kin = dense.kin[rows].reshape(*rows.shape, 3, 2)
    kin[..., 0, :] -= origin.astype(np.float32)
    if angle:
        kin = kin @ rot.T
    hist = kin.reshape(*rows.shape, 6)
    hist[~ok] = 0.0

    a_rows, a_ok = dense.rows(agents[None, :], fut_frames[:, None])
    agents_fut = (dense.pos[a_rows] - origin) @ rotation(angle).T
    agents_fut[~a_ok] = 0.0
    fut, f_ok = agents_fut[:, 0].copy(), a_ok[:, 0].copy()
    return {
        "hist": hist.astype(np.float32),
        "hist_mask": ok,
        "lane": np.where(ok, dense.lane[rows], -1).astype(np.int64),
        "agent_type": dense.vehicle_type[agents],
        "agent_size": dense.vehicle_size[agents],
        "fut": fut.astype(np.float32),
        "fut_mask": f_ok,
        "agents_fut": agents_fut.astype(np.float32),
        "agents_fut_mask": a_ok,
        "lat_maneuver": np.int64(sset.lat[i]),
        "lon_maneuver": np.int64(sset.lon[i]),
        "origin": origin.astype(np.float64),
        "heading": np.float64(angle),
        "meta": np.array([recording, dense.vehicle_id[veh], t], np.int64),
    }


class TrajectoryDataset(Dataset):
    """The samples of several recordings selected by per-recording index arrays."""

    def __init__(self, sets: Sequence[SampleSet], indices: Sequence[np.ndarray]) -> None:
        if len(sets) != len(indices):
            raise ValueError("one index array per sample set is required")
        self.sets = list(sets)
        self.recording = np.concatenate(
            [np.full(len(ix), k, np.int64) for k, ix in enumerate(indices)] or [np.zeros(0, int)]
        )
        self.local = np.concatenate([np.asarray(ix, np.int64) for ix in indices] or [[]])

    def __len__(self) -> int:
        return int(self.local.size)

    def agent_counts(self) -> np.ndarray:
        """Agents (target + neighbours) of every sample, without building the samples."""
        counts = np.empty(len(self), np.int64)
        for k, sset in enumerate(self.sets):
            rows = self.recording == k
            local = self.local[rows]
            counts[rows] = 1 + sset.nbr_ptr[local + 1] - sset.nbr_ptr[local]
        return counts

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        k = int(self.recording[i])
        return make_sample(self.sets[k], int(self.local[i]), k)
