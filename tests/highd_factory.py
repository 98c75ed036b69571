"""highD recordings (tracks, tracks meta, recording meta) written in the published layout."""

from __future__ import annotations

import numpy as np
import pandas as pd

UPPER = (8.51, 12.59, 16.43)  # lane ids 2, 3 (direction 1), median id 4
LOWER = (21.00, 24.96, 28.80)  # lane ids 5, 6 (direction 2)
MARKINGS = np.array(UPPER + LOWER)
TRACK_HEADER = (
    "frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity", "xAcceleration",
    "yAcceleration", "frontSightDistance", "backSightDistance", "dhw", "thw", "ttc",
    "precedingXVelocity", "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
    "leftFollowingId", "rightPrecedingId", "rightAlongsideId", "rightFollowingId", "laneId",
)  # fmt: skip
META_HEADER = (
    "id", "width", "height", "initialFrame", "finalFrame", "numFrames", "class",
    "drivingDirection", "traveledDistance", "minXVelocity", "maxXVelocity", "meanXVelocity",
    "minDHW", "minTHW", "minTTC", "numLaneChanges",
)  # fmt: skip


def lane_centre(lane_id: np.ndarray) -> np.ndarray:
    """Image y of a lane's centre (highD: laneId = searchsorted(markings, y) + 1)."""
    lane_id = np.asarray(lane_id)
    return (MARKINGS[lane_id - 2] + MARKINGS[lane_id - 1]) / 2


def vehicle(vid, frames, x_centre, lane_id, direction, kind="Car", length=4.5, width=1.8):
    """One vehicle's highD rows (bbox upper-left corner in image coordinates, 25 Hz)."""
    frames = np.asarray(frames)
    x_centre = np.asarray(x_centre, float)
    lane_id = np.broadcast_to(np.asarray(lane_id), frames.shape)
    y_centre = lane_centre(lane_id)
    vx = np.gradient(x_centre) * 25.0 if frames.size > 1 else np.zeros(frames.size)
    rows = pd.DataFrame(0.0, index=np.arange(frames.size), columns=TRACK_HEADER)
    rows["frame"], rows["id"], rows["laneId"] = frames, vid, lane_id
    rows["x"], rows["y"] = x_centre - length / 2, y_centre - width / 2
    rows["width"], rows["height"] = length, width
    rows["xVelocity"] = vx
    rows["class"], rows["drivingDirection"] = kind, direction
    return rows


def cruise(vid, direction, lane_id, x0, speed, first=1, n=400, kind="Car"):
    """Constant speed along the carriageway's travel (image -x for direction 1)."""
    frames = np.arange(first, first + n)
    sign = -1.0 if direction == 1 else 1.0
    return vehicle(vid, frames, x0 + sign * speed * (frames - first) / 25.0, lane_id, direction,
                   kind)  # fmt: skip


def write_recording(folder, vehicles, rec="01", frame_rate=25):
    """``rec``_tracks.csv, _tracksMeta.csv and _recordingMeta.csv in the published layout."""
    rows = pd.concat(vehicles, ignore_index=True)
    tracks = rows[list(TRACK_HEADER)].sort_values(["id", "frame"])
    int_cols = ["frame", "id", "laneId", "precedingId", "followingId", "leftPrecedingId",
                "leftAlongsideId", "leftFollowingId", "rightPrecedingId", "rightAlongsideId",
                "rightFollowingId"]  # fmt: skip
    tracks[int_cols] = tracks[int_cols].astype(int)
    tracks.to_csv(folder / f"{rec}_tracks.csv", index=False, float_format="%.3f")
    meta = rows.groupby("id", as_index=False).agg(
        width=("width", "first"), height=("height", "first"), initialFrame=("frame", "min"),
        finalFrame=("frame", "max"), numFrames=("frame", "size"), **{"class": ("class", "first")},
        drivingDirection=("drivingDirection", "first"),
    )  # fmt: skip
    for column, value in zip(META_HEADER[8:], (100.0, 20.0, 30.0, 25.0, -1, -1, -1, 0),
                             strict=True):  # fmt: skip
        meta[column] = value
    meta.to_csv(folder / f"{rec}_tracksMeta.csv", index=False)
    recording = pd.DataFrame([{
        "id": int(rec), "frameRate": frame_rate, "locationId": 2, "speedLimit": -1, "month": 9,
        "weekDay": "Tue", "startTime": "08:38", "duration": 901.56,
        "totalDrivenDistance": 1e4, "totalDrivenTime": 1e3, "numVehicles": len(meta),
        "numCars": len(meta), "numTrucks": 0,
        "upperLaneMarkings": ";".join(map(str, UPPER)),
        "lowerLaneMarkings": ";".join(map(str, LOWER)),
    }])  # fmt: skip
    recording.to_csv(folder / f"{rec}_recordingMeta.csv", index=False)
    return folder / f"{rec}_tracks.csv"
