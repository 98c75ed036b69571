"""ApolloScape recordings written in the published layout, for the reader and sample tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from safecast.data.apolloscape import (
    COLUMNS,
    apollo_window,
    build_apollo_samples,
    read_apolloscape,
)

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "apolloscape" / "prediction_train"
W = apollo_window()


def obj(oid, otype, frames, xy, heading=0.0, size=(4.5, 1.8, 1.5)):
    """Rows of one object; ``xy`` [T, 2] world positions (m) at ``frames`` (2 Hz)."""
    frames = np.asarray(frames)
    xy = np.asarray(xy, float).reshape(frames.size, 2)
    return pd.DataFrame({
        "frame_id": frames, "object_id": oid, "object_type": otype, "x": xy[:, 0],
        "y": xy[:, 1], "z": 38.8, "length": size[0], "width": size[1], "height": size[2],
        "heading": heading,
    })  # fmt: skip


def moving(oid, otype, velocity, start=(100.0, 50.0), frames=range(20), **kw):
    """Constant world velocity (m/s) from ``start``."""
    frames = np.asarray(frames)
    t = (frames - frames[0])[:, None] / 2.0
    return obj(oid, otype, frames, np.asarray(start) + t * np.asarray(velocity, float), **kw)


def write(path, *objects):
    """The published layout: one space-separated line per object and frame, sorted by frame."""
    rows = pd.concat(objects).sort_values(["frame_id", "object_id"], kind="stable")
    fmt = ["%d", "%d", "%d"] + ["%.3f"] * 7
    np.savetxt(path, rows[list(COLUMNS)].to_numpy(float), fmt=fmt, delimiter=" ")
    return path


def samples(path, window=W):
    tracks, _ = read_apolloscape(path)
    return build_apollo_samples(tracks, window)
