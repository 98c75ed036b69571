"""Value checks shared by the readers: finite used columns, integer ids, plausible lane ids.

The policy every reader follows (its docstring lists the columns it uses):

* NaN or ±inf in a *used* column: the row is dropped and counted in the :class:`DropReport`
  under ``non-finite <column>`` (a warning is logged); unused columns may hold anything numeric.
* a non-integer id (vehicle, frame, lane, class) or one outside ±(2³¹ - 1): a
  :class:`DataFormatError` naming file, line and field, since no row of such a file can be
  trusted to be what the columns say.
* a lane id outside ``0..MAX_LANE_ID``: the row is kept with lane -1 (unknown) and counted as
  flagged.

Finite but implausible coordinates, speeds, track spans and gaps are checked where they
would cost memory or precision, by :func:`safecast.data.tracks.densify`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from safecast.data.errors import DataFormatError, DropReport

MAX_ID = 2**31 - 1
MAX_LANE_ID = 99

ErrorAt = Callable[[str, int], DataFormatError]
"""``error(what, row)``: a :class:`DataFormatError` naming the file and the row's line."""


def finite_rows(values: np.ndarray, names: Sequence[str], report: DropReport) -> np.ndarray:
    """Mask of rows of ``values`` [R, C] with every column finite; drops counted per column.

    A row with several non-finite fields is counted once, under its first such column.
    """
    bad = ~np.isfinite(values)
    rows = bad.any(axis=1)
    first = np.argmax(bad[rows], axis=1)
    for name, count in zip(names, np.bincount(first, minlength=len(names)), strict=True):
        report.drop(f"NaN or inf in {name}", int(count))
    return ~rows


def integer_ids(values: np.ndarray, name: str, error: ErrorAt, rows: np.ndarray) -> np.ndarray:
    """``values`` as int64; a non-integer or out-of-range value is an error at its row.

    ``rows`` are the values' data-row numbers in the file (for the line in the message).
    """
    bad = (np.abs(values) > MAX_ID) | (values != np.round(values))
    if bad.any():
        at = int(np.argmax(bad))
        raise error(
            f"field {name}: expected an integer within ±{MAX_ID}, found {values[at]:.10g}",
            int(rows[at]),
        )
    return values.astype(np.int64)


def plausible_lanes(lane: np.ndarray, name: str, report: DropReport) -> np.ndarray:
    """Lane ids with those outside ``0..MAX_LANE_ID`` (and -1) set to -1, counted as flagged."""
    off = (lane < 0) | (lane > MAX_LANE_ID)
    flagged = int((off & (lane != -1)).sum())
    report.flag(f"{name} outside 0..{MAX_LANE_ID}: lane unknown (-1)", flagged)
    return np.where(off, -1, lane)
