"""ApolloScape trajectory challenge: its result-file format and its scoring rules.

Result file: one line per object per predicted frame, ``frame_id object_id object_type
position_x position_y`` (world frame, metres), 6 predicted frames after every 6 observed ones.
Ground truth: the challenge's trajectory layout (``frame_id object_id object_type position_x
position_y ...``; only the first five columns are read). Considered objects
(``considered_objects.txt``): one line per block, the ids scored in that block separated by
spaces.

Scoring (:func:`evaluate`), the rules of the challenge's own evaluation script:

- a file's frames are taken in the order their ids first appear (not sorted), each frame's rows
  being one run of consecutive lines; every 6 frames of the result form a block, and the result's
  frame ``k`` of a block is paired with the ground truth's frame ``k`` of the same block,
  whatever the two frame ids are;
- in block ``b`` a ground-truth point is scored when its object is on line ``b`` of the
  considered objects (every object when no such file is given) and its type is 1–4 (type 5,
  "others", and any other type is skipped); a scored point without a prediction of that object
  in the paired result frame costs :data:`MISSING_ERROR_M`;
- ADE per class is the mean error over the class's scored points, FDE the mean over its scored
  points in each block's 6th (last) frame; vehicle = types 1 and 2, pedestrian = 3,
  bicycle = 4;
- WSADE = 0.20 ADE_vehicle + 0.58 ADE_pedestrian + 0.22 ADE_bicycle, WSFDE likewise.

Where the challenge's script would silently drop or misread input this module stops with an
error naming the file and line instead: a frame whose rows are not consecutive, two predictions
of one object in one frame, a result with more blocks than the ground truth or than the
considered-objects file has lines, a considered-objects file whose line count is not the
ground truth's block count, a result whose frames are not whole blocks, a ground truth without
a point to score (no object of types 1-4, or none considered). Ground-truth blocks (and their
considered lines) past the result's are not scored, as by the script, with a warning. A class
with no scored point has score NaN (the challenge's script divides by zero).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from safecast.data.errors import DataFormatError, log
from safecast.evaluation.metrics import APOLLO_TYPE_GROUPS, APOLLO_WEIGHTS

BLOCK = 6
"""Frames per challenge block (observed and predicted alike)."""
MISSING_ERROR_M = 100.0
"""Error charged for a scored ground-truth point without a prediction."""
RESULT_COLUMNS = ("frame_id", "object_id", "object_type", "position_x", "position_y")
_KEY = 10**12
"""Multiplier that packs (frame position, object id) into one integer key."""


def _lines(path: Path | str, what: str) -> list[str]:
    """The text lines of ``path``; a missing, non-file or binary path is a ``DataFormatError``."""
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(path, f"no such file (expected {what})")
    try:
        return path.read_text().splitlines()
    except UnicodeDecodeError:
        raise DataFormatError(path, f"not a text file (expected {what})") from None


def read_points(path: Path | str) -> np.ndarray:
    """The first five columns of a result or trajectory file as ``[P, 5]`` float64 rows
    (frame, object, type, x, y), in file order. A malformed line, or a frame whose rows are not
    one run of consecutive lines, is an error naming the file and line."""
    rows = []
    run_start: dict[float, int] = {}
    previous = None
    for number, line in enumerate(_lines(path, "a trajectory or result file"), start=1):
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
        frame = values[0]
        if frame != previous:
            if frame in run_start:
                raise DataFormatError(
                    path,
                    f"frame {frame:g} again after other frames (its rows began at line "
                    f"{run_start[frame]}); each frame's rows must be consecutive lines",
                    number,
                )
            run_start[frame] = number
            previous = frame
        rows.append(values)
    if not rows:
        raise DataFormatError(path, "no rows")
    return np.asarray(rows, np.float64)


def read_considered(path: Path | str) -> list[set[int]]:
    """``considered_objects.txt``: per block (line), the set of object ids scored in it."""
    blocks = []
    lines = _lines(path, "one line of object ids per block")
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise DataFormatError(path, "no lines (expected one line of object ids per block)")
    for number, line in enumerate(lines, start=1):
        try:
            blocks.append({int(token) for token in line.split()})
        except ValueError:
            raise DataFormatError(
                path, f"expected object ids separated by spaces, got {line.strip()!r}", number
            ) from None
    return blocks


def frame_positions(frames: np.ndarray) -> np.ndarray:
    """Per row, the position of its frame among the distinct frames in order of first
    appearance (the challenge's frame index)."""
    _, first, inverse = np.unique(frames, return_index=True, return_inverse=True)
    rank = np.empty(first.size, np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)
    return rank[inverse.reshape(-1)]


def _blocks(positions: np.ndarray, name: str) -> int:
    frames = int(positions.max()) + 1 if positions.size else 0
    if frames % BLOCK:
        raise DataFormatError(name, f"{frames} distinct frames, not whole blocks of {BLOCK}")
    return frames // BLOCK


def evaluate(
    ground_truth: np.ndarray,
    result: np.ndarray,
    considered: Sequence[set[int]] | None = None,
    names: tuple[str, str, str] = ("ground truth", "result", "considered objects"),
) -> dict[str, float]:
    """Challenge scores of ``result`` against ``ground_truth`` (rows from :func:`read_points`,
    in file order), with ``considered`` (from :func:`read_considered`; None scores every
    object): ``ade_<class>``, ``fde_<class>`` for vehicle, pedestrian, bicycle, ``wsade``,
    ``wsfde``, ``missing_points`` and ``scored_points``. ``names`` (the files) label errors."""
    gt_pos, res_pos = frame_positions(ground_truth[:, 0]), frame_positions(result[:, 0])
    gt_blocks, blocks = _blocks(gt_pos, names[0]), _blocks(res_pos, names[1])
    if gt_blocks < blocks:
        raise DataFormatError(
            names[1], f"{blocks} blocks of {BLOCK} frames, {names[0]} {gt_blocks}"
        )
    if considered is not None and len(considered) < blocks:
        raise DataFormatError(
            names[2], f"{len(considered)} lines, expected one per block of {names[1]}: {blocks}"
        )
    if considered is not None and len(considered) != gt_blocks:
        raise DataFormatError(
            names[2], f"{len(considered)} lines, expected one per block of {names[0]}: {gt_blocks}"
        )
    unscored = gt_blocks - blocks
    if unscored:
        log.warning(
            "%s has %d blocks: the last %d block(s) of %s%s are not scored (as by the "
            "challenge's script)", names[1], blocks, unscored, names[0],
            "" if considered is None else f" and line(s) past {blocks} of {names[2]}",
        )  # fmt: skip
    res_keys = res_pos * _KEY + result[:, 1].astype(np.int64)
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
    if not scored.any():
        raise DataFormatError(
            names[0], "no object of a scored type (1-4: vehicles, pedestrians, bicycles)"
        )
    if considered is not None:
        pairs = [b * _KEY + i for b, block in enumerate(considered[:blocks]) for i in block]
        wanted = np.array(pairs, np.int64)
        scored &= np.isin((gt_pos // BLOCK) * _KEY + ids, wanted)
    scored &= gt_pos < blocks * BLOCK
    if not scored.any():
        raise DataFormatError(
            names[2] if considered is not None else names[0],
            f"no object of types 1-4 to score in the {blocks} block(s) of {names[1]}",
        )
    gt, pos, ids, types = ground_truth[scored], gt_pos[scored], ids[scored], types[scored]
    keys = pos * _KEY + ids
    at = np.searchsorted(sorted_keys, keys).clip(max=sorted_keys.size - 1)
    found = sorted_keys[at] == keys
    predicted = result[order[at], 3:5]
    error = np.where(found, np.hypot(*(predicted - gt[:, 3:5]).T), MISSING_ERROR_M)
    final = pos % BLOCK == BLOCK - 1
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
    scores["scored_points"] = float(found.size)
    return scores


def write_result(path: Path, rows: np.ndarray) -> None:
    """Write ``[P, 5]`` rows (frame, object, type, x, y) in the result format, sorted by frame
    then object."""
    rows = rows[np.lexsort((rows[:, 1], rows[:, 0]))]
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, rows, fmt=["%d", "%d", "%d", "%.4f", "%.4f"], delimiter=" ")


def write_considered(path: Path, blocks: Sequence[Sequence[int]]) -> None:
    """Write ``considered_objects.txt``: one line per block, its object ids separated by
    spaces."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(" ".join(str(int(i)) for i in block) + "\n" for block in blocks))
