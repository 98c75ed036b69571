"""ApolloScape trajectory challenge: its result-file format and its scoring rules.

Result file: one line per object per predicted frame, ``frame_id object_id object_type
position_x position_y`` (world frame, metres), 6 predicted frames after every 6 observed ones.
Ground truth: the challenge's trajectory layout (``frame_id object_id object_type position_x
position_y ...``; only the first five columns are read).

Scoring (:func:`evaluate`), as the challenge states it:
- the distinct frames of the ground truth and of the result, each sorted, are cut into blocks of
  6; a result frame is paired with the ground-truth frame at the same position of the same block;
- only ground-truth objects of types 1-4 are scored (and, when ``objects`` is given, only those
  ids); a scored point without a prediction counts as a 100 m error;
- ADE per class is the mean error over the class's points, FDE the mean over its objects' last
  point in each block; vehicle = types 1 and 2, pedestrian = 3, bicycle = 4;
- WSADE = 0.20 ADE_vehicle + 0.58 ADE_pedestrian + 0.22 ADE_bicycle, WSFDE likewise.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from safecast.data.errors import DataFormatError
from safecast.metrics import APOLLO_TYPE_GROUPS, APOLLO_WEIGHTS

BLOCK = 6
"""Frames per challenge block (observed and predicted alike)."""
MISSING_ERROR_M = 100.0
"""Error charged for a scored ground-truth point without a prediction."""
RESULT_COLUMNS = ("frame_id", "object_id", "object_type", "position_x", "position_y")


def read_points(path: Path | str) -> np.ndarray:
    """The first five columns of a result or trajectory file as ``[P, 5]`` float64 rows
    (frame, object, type, x, y); a malformed line is an error naming the file and line."""
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(path, "no such file")
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) < len(RESULT_COLUMNS):
            raise DataFormatError(
                path,
                f"expected at least {len(RESULT_COLUMNS)} columns ({' '.join(RESULT_COLUMNS)}), "
                f"got {len(fields)}",
                number,
            )
        try:
            values = [float(v) for v in fields[: len(RESULT_COLUMNS)]]
        except ValueError:
            raise DataFormatError(
                path,
                f"expected numbers in {' '.join(RESULT_COLUMNS)}, "
                f"got {' '.join(fields[: len(RESULT_COLUMNS)])!r}",
                number,
            ) from None
        if not np.isfinite(values).all():
            raise DataFormatError(path, "non-finite value", number)
        rows.append(values)
    if not rows:
        raise DataFormatError(path, "no rows")
    return np.asarray(rows, np.float64)


def read_object_ids(path: Path | str) -> set[int]:
    """Object ids to score: one per line, or the object_id column (2nd) of a trajectory file
    such as ``prediction_test.txt``."""
    ids = set()
    for number, line in enumerate(Path(path).read_text().splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        token = fields[0] if len(fields) == 1 else fields[1]
        try:
            ids.add(int(float(token)))
        except ValueError:
            raise DataFormatError(path, f"expected an object id, got {token!r}", number) from None
    return ids


def _block_positions(frames: np.ndarray, name: str) -> tuple[np.ndarray, int]:
    """(block index * BLOCK + position) per row, and the number of blocks."""
    distinct = np.unique(frames)
    if distinct.size % BLOCK:
        raise DataFormatError(name, f"{distinct.size} distinct frames, not whole blocks of {BLOCK}")
    return np.searchsorted(distinct, frames), distinct.size // BLOCK


def evaluate(
    ground_truth: np.ndarray,
    result: np.ndarray,
    objects: Iterable[int] | None = None,
    names: tuple[str, str] = ("ground truth", "result"),
) -> dict[str, float]:
    """Challenge scores of ``result`` against ``ground_truth`` (rows from :func:`read_points`):
    ``ade_<class>``, ``fde_<class>`` for vehicle, pedestrian, bicycle, ``wsade``, ``wsfde`` and
    ``missing_points``. ``names`` (the files) label error messages."""
    gt_slot, gt_blocks = _block_positions(ground_truth[:, 0], names[0])
    res_slot, res_blocks = _block_positions(result[:, 0], names[1])
    if gt_blocks != res_blocks:
        raise DataFormatError(
            names[1], f"{res_blocks} blocks of {BLOCK} frames, {names[0]} {gt_blocks}"
        )
    res_keys = res_slot * 10**12 + result[:, 1].astype(np.int64)
    order = np.argsort(res_keys, kind="stable")
    sorted_keys = res_keys[order]
    duplicated = sorted_keys[1:] == sorted_keys[:-1]
    if duplicated.any():
        row = order[1:][duplicated][0]
        raise DataFormatError(
            names[1],
            f"two predictions for object {int(result[row, 1])} at frame {int(result[row, 0])}",
        )
    types = ground_truth[:, 2].astype(np.int64)
    ids = ground_truth[:, 1].astype(np.int64)
    scored = np.isin(types, [c for codes in APOLLO_TYPE_GROUPS.values() for c in codes])
    if objects is not None:
        scored &= np.isin(ids, list(objects))
    gt, slot, ids, types = ground_truth[scored], gt_slot[scored], ids[scored], types[scored]
    keys = slot * 10**12 + ids
    at = np.searchsorted(sorted_keys, keys).clip(max=max(sorted_keys.size - 1, 0))
    found = sorted_keys[at] == keys if sorted_keys.size else np.zeros(keys.size, bool)
    predicted = result[order[at], 3:5]
    error = np.where(found, np.hypot(*(predicted - gt[:, 3:5]).T), MISSING_ERROR_M)
    owner = (slot // BLOCK) * 10**12 + ids
    by_owner = np.lexsort((slot, owner))
    final = np.zeros(error.size, bool)
    final[by_owner[np.r_[owner[by_owner][1:] != owner[by_owner][:-1], True]]] = True
    scores: dict[str, float] = {}
    for name, codes in APOLLO_TYPE_GROUPS.items():
        member = np.isin(types, codes)
        scores[f"ade_{name}"] = float(error[member].mean()) if member.any() else float("nan")
        last = member & final
        scores[f"fde_{name}"] = float(error[last].mean()) if last.any() else float("nan")
    for metric in ("ade", "fde"):
        scores[f"ws{metric}"] = sum(
            APOLLO_WEIGHTS[name] * scores[f"{metric}_{name}"] for name in APOLLO_TYPE_GROUPS
        )
    scores["missing_points"] = float((~found).sum())
    return scores


def write_result(path: Path, rows: np.ndarray) -> None:
    """Write ``[P, 5]`` rows (frame, object, type, x, y) in the result format, sorted by frame
    then object."""
    rows = rows[np.lexsort((rows[:, 1], rows[:, 0]))]
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, rows, fmt=["%d", "%d", "%d", "%.4f", "%.4f"], delimiter=" ")
