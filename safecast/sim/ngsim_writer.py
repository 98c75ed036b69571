"""Write a recording as an NGSIM raw trajectory file (US-101 ``trajectories-*.txt`` layout).

18 whitespace-separated columns, no header, feet / ft/s / ft/s², rows sorted by Vehicle_ID then
Frame_ID. Preceding/Following are the nearest vehicles ahead/behind in the same lane (0 if none);
Space_Headway is the front-to-front gap to the preceding vehicle in ft and Time_Headway that gap
divided by the speed in s. As in the NGSIM files, both are 0 without a preceding vehicle, and
Time_Headway is 9999.99 for a stopped vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from safecast.core.io import atomic_path
from safecast.core.ngsim_format import FEET, RAW_COLUMNS

FT_PER_M = 1.0 / FEET
NO_HEADWAY = 9999.99


@dataclass(frozen=True)
class Recording:
    """One row per vehicle and 10 Hz frame, SI units, road frame (see ``network``).

    ``vehicle`` holds NGSIM integer ids, ``frame`` Frame_IDs from 1, ``local_x``/``local_y`` the
    front-centre lateral (from the left road edge) and longitudinal (from the window start)
    position, ``global_x``/``global_y`` the same point in SUMO's network frame.
    """

    vehicle: np.ndarray
    frame: np.ndarray
    local_x: np.ndarray
    local_y: np.ndarray
    global_x: np.ndarray
    global_y: np.ndarray
    length: np.ndarray
    width: np.ndarray
    v_class: np.ndarray
    speed: np.ndarray
    accel: np.ndarray
    lane: np.ndarray


def _neighbours(r: Recording) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Preceding id, following id and front-to-front gap (m, 0 if none) for every row."""
    order = np.lexsort((r.local_y, r.lane, r.frame))
    vid, y = r.vehicle[order], r.local_y[order]
    same = (r.frame[order][1:] == r.frame[order][:-1]) & (r.lane[order][1:] == r.lane[order][:-1])
    preceding, following, gap = np.zeros_like(vid), np.zeros_like(vid), np.zeros_like(y)
    preceding[:-1] = np.where(same, vid[1:], 0)
    following[1:] = np.where(same, vid[:-1], 0)
    gap[:-1] = np.where(same, y[1:] - y[:-1], 0.0)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return preceding[rank], following[rank], gap[rank]


def to_frame(r: Recording, time_origin_ms: int) -> pd.DataFrame:
    """The NGSIM table (feet), sorted by Vehicle_ID then Frame_ID."""
    preceding, following, gap = _neighbours(r)
    _, inverse, counts = np.unique(r.vehicle, return_inverse=True, return_counts=True)
    speed_ft = r.speed * FT_PER_M
    gap_ft = gap * FT_PER_M
    moving = speed_ft > 1e-3
    headway = np.where(
        preceding == 0, 0.0, np.where(moving, gap_ft / np.where(moving, speed_ft, 1.0), NO_HEADWAY)
    )
    table = pd.DataFrame(
        {
            "Vehicle_ID": r.vehicle,
            "Frame_ID": r.frame,
            "Total_Frames": counts[inverse],
            "Global_Time": time_origin_ms + (r.frame - 1) * 100,
            "Local_X": np.round(r.local_x * FT_PER_M, 3),
            "Local_Y": np.round(r.local_y * FT_PER_M, 3),
            "Global_X": np.round(r.global_x * FT_PER_M, 3),
            "Global_Y": np.round(r.global_y * FT_PER_M, 3),
            "v_Length": np.round(r.length * FT_PER_M, 2),
            "v_Width": np.round(r.width * FT_PER_M, 2),
            "v_Class": r.v_class,
            "v_Vel": np.round(speed_ft, 2),
            "v_Acc": np.round(r.accel * FT_PER_M, 2),
            "Lane_ID": r.lane,
            "Preceding": preceding,
            "Following": following,
            "Space_Headway": np.round(gap_ft, 2),
            "Time_Headway": np.round(np.minimum(headway, NO_HEADWAY), 2),
        },
        columns=list(RAW_COLUMNS),
    )
    return table.sort_values(["Vehicle_ID", "Frame_ID"], kind="stable", ignore_index=True)


def write(r: Recording, path: Path, time_origin_ms: int) -> Path:
    """Write ``r`` to ``path`` atomically (``safecast.core.io.atomic_path``)."""
    with atomic_path(path) as tmp:
        frame = to_frame(r, time_origin_ms)
        frame.to_csv(tmp, sep=" ", header=False, index=False, lineterminator="\n")
    return path
