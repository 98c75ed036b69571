"""Draw one contract sample (``safecast.core.contract``) to a PNG, in metres, target frame.

Target red, neighbours blue; history solid with a dot at ``t``, the target's ground-truth future
dashed. Where lane ids are known, lane boundaries are drawn as light lines from a fit
``x = c + w * lane`` over the observed agents (the sample carries ids, not lane geometry).
Uses matplotlib's Agg canvas directly, so no global backend is touched.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from safecast.core.contract import AgentType
from safecast.core.errors import ConfigError
from safecast.data.datamodule import TrajectoryDataModule

DEFAULT_LANE_WIDTH_M = 3.7


def _lane_boundaries(x: np.ndarray, lane: np.ndarray) -> np.ndarray:
    """Lateral positions of the boundaries of lanes min..max from observed (x, lane) pairs."""
    ids = np.unique(lane)
    if ids.size > 1:
        width, offset = np.polyfit(lane.astype(float), x, 1)
    else:
        width = DEFAULT_LANE_WIDTH_M
        offset = float(np.median(x)) - width * ids[0]
    edges = np.arange(ids.min(), ids.max() + 2) - 0.5
    return offset + width * edges


def plot_sample(sample: dict, path: Path, title: str = "") -> Path:
    """Write ``sample`` (numpy arrays as a ``Dataset`` returns them) to ``path`` as PNG."""
    hist = np.asarray(sample["hist"])
    mask = np.asarray(sample["hist_mask"]).astype(bool)
    lane = np.asarray(sample["lane"])
    fut = np.asarray(sample["fut"])[np.asarray(sample["fut_mask"]).astype(bool)]
    agent_type = np.asarray(sample["agent_type"])

    fig = Figure(figsize=(6, 8), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    known = mask & (lane >= 0)
    y_all = np.concatenate([hist[..., 1][mask], fut[:, 1], [0.0]])
    if known.any():
        for edge in _lane_boundaries(hist[..., 0][known], lane[known]):
            ax.plot([edge, edge], [y_all.min() - 2, y_all.max() + 2], color="0.85", lw=1, zorder=0)
    for n in range(hist.shape[1] - 1, -1, -1):
        seen = mask[:, n]
        if not seen.any():
            continue
        color = "tab:red" if n == 0 else "tab:blue"
        label = "target history" if n == 0 else ("neighbour history" if n == 1 else None)
        ax.plot(hist[seen, n, 0], hist[seen, n, 1], "-", color=color, lw=2 if n == 0 else 1.2,
                label=label)  # fmt: skip
        ax.plot(hist[seen, n, 0][-1:], hist[seen, n, 1][-1:], "o", color=color, ms=4)
    if fut.size:
        ax.plot(np.r_[0.0, fut[:, 0]], np.r_[0.0, fut[:, 1]], "--", color="tab:red", lw=2,
                label="target future (ground truth)")  # fmt: skip
    kind = AgentType(int(agent_type[0])).name.lower() if agent_type.size else "?"
    ax.set_title(f"{title}\ntarget: {kind}, {hist.shape[1] - 1} neighbour(s)".strip())
    ax.set_xlabel("lateral x (m, right of travel)")
    ax.set_ylabel("longitudinal y (m, travel)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, color="0.93", lw=0.5)
    ax.legend(loc="best", fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", bbox_inches="tight")
    return path


def plot_from_datamodule(dm: TrajectoryDataModule, split: str, index: int, path: Path) -> Path:
    """Plot sample ``index`` of ``split`` ("train", "val" or "test") of a TrajectoryDataModule."""
    dm.setup()
    if split not in dm.datasets:
        raise ConfigError(f"--split {split!r}: choose one of {sorted(dm.datasets)}")
    dataset = dm.datasets[split]
    if not 0 <= index < len(dataset):
        raise ConfigError(
            f"--index {index}: the {split} split has {len(dataset)} samples (0 to "
            f"{len(dataset) - 1})"
        )
    sample = dataset[index]
    rec, vehicle, frame = (int(v) for v in sample["meta"])
    name = dm.sets[rec].dense.name
    title = f"{type(dm).__name__} {split}[{index}]: {name}, agent {vehicle}, frame {frame}"
    return plot_sample(sample, path, title)
