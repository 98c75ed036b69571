"""The one sample/batch contract every dataset produces ("one sample, one batch").

A sample is one target at one time ``t`` with ``N`` agents, index 0 being the target. Every
quantity is SI and expressed in the target frame at ``t``: origin at the target, ``y`` along the
direction of travel, ``x`` lateral (positive to the right of travel).

Sample (numpy, as returned by a ``Dataset``)::

    hist        [T_h, N, 6] float32  x, y, vx, vy, ax, ay (0 where masked)
    hist_mask   [T_h, N]    bool     agent observed at that step
    lane        [T_h, N]    int64    lane id, -1 where unknown or masked
    agent_type  [N]         int64    AgentType code
    agent_size  [N, 3]      float32  bounding box: length, width (m; 0 unknown) and how far
                                     behind the position its centre lies along the direction of
                                     travel (NGSIM's front-centre positions: length / 2):
                                     scoring only (collision rate), no model reads it
    fut         [T_f, 2]    float32  target's future x, y (0 where masked)
    fut_mask    [T_f]       bool
    agents_fut  [T_f, N, 2] float32  every agent's true future x, y (index 0 = ``fut``; 0 where
                                     masked): scoring only (RSS violations), no model reads it
    agents_fut_mask [T_f, N] bool
    lat_maneuver, lon_maneuver       int64 scalars (LatManeuver, LonManeuver)
    origin      [2]         float64  target position at t in the dataset frame (m)
    heading     []          float64  rotation (rad) from dataset frame to target frame
    meta        [3]         int64    recording index, vehicle id, frame id of t

A batch stacks samples and pads ``N`` to the largest in the batch (``collate``); padded agents
have ``hist_mask`` False, ``lane`` -1 and ``agent_type`` ``AgentType.PAD``.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import IntEnum

import numpy as np
import torch

HIST_FEATURES = ("x", "y", "vx", "vy", "ax", "ay")


class LatManeuver(IntEnum):
    """Lateral maneuver classes (CS-LSTM order: keep, left, right)."""

    KEEP = 0
    LEFT = 1
    RIGHT = 2


class LonManeuver(IntEnum):
    """Longitudinal maneuver classes."""

    CONSTANT = 0
    ACCELERATE = 1
    DECELERATE = 2


class AgentType(IntEnum):
    """Agent type codes (ApolloScape's; highway datasets map onto them)."""

    PAD = 0
    SMALL_VEHICLE = 1
    BIG_VEHICLE = 2
    PEDESTRIAN = 3
    BICYCLE = 4
    OTHER = 5


NUM_AGENT_TYPES = len(AgentType)

PER_AGENT_FILL = {"hist": 0.0, "hist_mask": False, "lane": -1, "agents_fut": 0.0,
                  "agents_fut_mask": False}  # fmt: skip
"""Keys whose agent axis (axis 1 in a sample) ``collate`` pads, and their padding value
(``agents_fut*`` are optional: a source without them leaves them out)."""


def _pad_agents(arrays: Sequence[np.ndarray], n_max: int, axis: int, fill: float) -> np.ndarray:
    shape = list(arrays[0].shape)
    shape[axis] = n_max
    out = np.full((len(arrays), *shape), fill, dtype=arrays[0].dtype)
    for i, a in enumerate(arrays):
        index = [i] + [slice(None)] * a.ndim
        index[axis + 1] = slice(0, a.shape[axis])
        out[tuple(index)] = a
    return out


def collate(samples: Sequence[dict[str, np.ndarray]]) -> dict[str, torch.Tensor]:
    """Stack samples into a batch, padding the agent axis to the largest ``N`` in the batch."""
    n_max = max(s["hist"].shape[1] for s in samples)
    batch = {
        key: _pad_agents([s[key] for s in samples], n_max, 1, fill)
        for key, fill in PER_AGENT_FILL.items()
        if key in samples[0]
    }
    batch["agent_type"] = _pad_agents([s["agent_type"] for s in samples], n_max, 0, AgentType.PAD)
    if "agent_size" in samples[0]:
        batch["agent_size"] = _pad_agents([s["agent_size"] for s in samples], n_max, 0, 0.0)
    for key in ("fut", "fut_mask", "lat_maneuver", "lon_maneuver", "origin", "heading", "meta"):
        batch[key] = np.stack([np.asarray(s[key]) for s in samples])
    return {k: torch.from_numpy(v) for k, v in batch.items()}
