"""Training-time augmentation: mirroring a scene about the target's direction of travel.

In the target frame (``y`` along travel, ``x`` lateral) the mirror image of a scene is as
plausible as the scene: ``x``, ``vx`` and ``ax`` of every agent change sign, the target's future
``x`` too, and a left lane change becomes a right one. Lane ids are kept: the RSS lane relations
use only their differences' size (same / adjacent), which mirroring keeps.
"""

from __future__ import annotations

import torch
from torch import Tensor

from safecast.core.contract import LatManeuver

LATERAL_FEATURES = (0, 2, 4)
"""Indices of ``x, vx, ax`` in the history features."""


def mirror(batch: dict[str, Tensor], flip: Tensor) -> dict[str, Tensor]:
    """A copy of ``batch`` with the samples where ``flip [B]`` (bool) is set mirrored."""
    out = dict(batch)
    sign = torch.ones(batch["hist"].shape[-1], dtype=batch["hist"].dtype, device=flip.device)
    sign[list(LATERAL_FEATURES)] = -1.0
    out["hist"] = torch.where(flip[:, None, None, None], batch["hist"] * sign, batch["hist"])
    fut_sign = torch.tensor([-1.0, 1.0], dtype=batch["fut"].dtype, device=flip.device)
    out["fut"] = torch.where(flip[:, None, None], batch["fut"] * fut_sign, batch["fut"])
    if "agents_fut" in batch:
        futures = batch["agents_fut"]
        out["agents_fut"] = torch.where(flip[:, None, None, None], futures * fut_sign, futures)
    lat = batch["lat_maneuver"]
    swapped = torch.where(
        lat == LatManeuver.LEFT, int(LatManeuver.RIGHT),
        torch.where(lat == LatManeuver.RIGHT, int(LatManeuver.LEFT), lat),
    )  # fmt: skip
    out["lat_maneuver"] = torch.where(flip, swapped, lat)
    return out
