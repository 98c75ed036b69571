"""Text-table parsing shared by the readers: every failure is a :class:`DataFormatError`.

Two layouts: whitespace-separated numbers without header (NGSIM raw, ApolloScape) and
comma-separated files with a header (NGSIM CSV export, highD). Both are parsed by pandas' C
engine on the fast path; only a file that fails or has holes takes the slow diagnosis path,
which names the offending line. Line numbers are 1-based file lines (``\\n``, ``\\r\\n`` or
``\\r`` end a line, as pandas reads them); blank lines carry no data row.
"""

from __future__ import annotations

import csv
import io
import itertools
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from safecast.data.errors import DataFormatError

_LINE_END = re.compile(rb"\r\n|\r|\n")


@dataclass
class TextSource:
    """A text file's bytes, and the file lines of its data rows (computed on error paths)."""

    path: Path
    text: bytes
    header_lines: int = 0

    @classmethod
    def read(cls, path: Path, what: str, header_lines: int = 0) -> TextSource:
        """Read ``path``; an empty or blank file is an error (``what`` says what it should hold)."""
        text = path.read_bytes()
        if not text.strip():
            raise DataFormatError(path, f"empty file: expected {what}")
        return cls(path, text, header_lines)

    def lines(self) -> list[bytes]:
        return _LINE_END.split(self.text)

    def data_lines(self) -> np.ndarray:
        """1-based file line of every data row (non-blank lines after the header)."""
        used = np.nonzero([bool(line.strip()) for line in self.lines()])[0] + 1
        return used[self.header_lines :]

    def line_of(self, row: int) -> int | None:
        lines = self.data_lines()
        return int(lines[row]) if 0 <= row < lines.size else None

    def error(self, what: str, row: int | None = None) -> DataFormatError:
        """An error naming the file and, for a data row index, its line."""
        return DataFormatError(self.path, what, None if row is None else self.line_of(row))

    def head(self, count: int) -> list[tuple[int, bytes]]:
        """(1-based number, content) of the first ``count`` non-blank lines, read lazily."""
        found: list[tuple[int, bytes]] = []
        start = 0
        ends = itertools.chain(_LINE_END.finditer(self.text), [None])
        for number, match in enumerate(ends, start=1):
            line = self.text[start : len(self.text) if match is None else match.start()]
            if line.strip():
                found.append((number, line))
            if len(found) == count or match is None:
                return found
            start = match.end()
        return found


def read_table(source: TextSource, columns: Sequence[str]) -> pd.DataFrame:
    """Whitespace-separated numbers, exactly ``len(columns)`` per line, as float64 columns.

    ``nan``/``inf`` tokens are numbers here (the reader decides what to do with them); a line
    with another field count or a non-numeric field is an error naming the line.
    """
    number, first = source.head(1)[0]
    count = len(first.split())
    if count != len(columns):
        raise _field_count_error(source, columns, count, number)
    try:
        frame = pd.read_csv(
            io.BytesIO(source.text), sep=r"\s+", header=None, names=list(columns),
            index_col=False, dtype=np.float64, engine="c", quoting=csv.QUOTE_NONE,
            encoding_errors="replace",
        )  # fmt: skip
    except (ValueError, pd.errors.ParserError) as err:
        raise _diagnose_table(source, columns) or source.error(f"unreadable table: {err}") from None
    if frame.isna().any(axis=None):
        error = _diagnose_table(source, columns)
        if error is not None:
            raise error
    return frame


def _field_count_error(
    source: TextSource, columns: Sequence[str], found: int, line: int
) -> DataFormatError:
    return DataFormatError(
        source.path, f"expected {len(columns)} whitespace-separated fields "
        f"({' '.join(columns)}), found {found}", line,
    )  # fmt: skip


def _diagnose_table(source: TextSource, columns: Sequence[str]) -> DataFormatError | None:
    """Error path only: the first line with a wrong field count or a non-numeric field."""
    lines = pd.Series([line.decode("utf-8", "replace") for line in source.lines()])
    fields = lines.str.split()
    counts = fields.str.len()
    bad = (counts > 0) & (counts != len(columns))
    if bad.any():
        at = int(np.argmax(bad.to_numpy()))
        return _field_count_error(source, columns, int(counts[at]), at + 1)
    used = counts > 0
    table = pd.DataFrame(fields[used].tolist(), index=np.nonzero(used.to_numpy())[0] + 1)
    for k, name in enumerate(columns):
        wrong = ~table[k].map(_is_number)
        if wrong.any():
            line = int(table.index[int(np.argmax(wrong.to_numpy()))])
            return DataFormatError(
                source.path, f"field {name}: expected a number, found {table[k].loc[line]!r}", line
            )
    return None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_csv_table(
    source: TextSource, required: Sequence[str], case_insensitive: bool = False
) -> pd.DataFrame:
    """A comma-separated file with one header line, as strings/numbers (pandas' inference).

    Errors: a ``required`` column missing or given twice (also differing only in case when
    ``case_insensitive``), a data line with another field count than the header, a header
    without data rows.
    """
    lines = source.head(2)
    number, header_line = lines[0]
    header = [name.strip() for name in next(csv.reader([header_line.decode("utf-8", "replace")]))]
    _check_header(source, header, required, case_insensitive)
    if len(lines) < 2:
        raise DataFormatError(source.path, f"no data rows after the header (line {number})")
    _check_first_row(source, lines[1], len(header))
    try:
        frame = pd.read_csv(
            io.BytesIO(source.text), engine="c", low_memory=False, index_col=False,
            encoding_errors="replace",
        )  # fmt: skip
    except pd.errors.ParserError as err:
        found = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", str(err))
        if found is None:
            raise source.error(f"not a well-formed CSV file: {err}") from None
        expected, line, saw = map(int, found.groups())
        raise DataFormatError(
            source.path, f"expected {expected} comma-separated fields, found {saw}", line
        ) from None
    except ValueError as err:
        raise source.error(f"not a well-formed CSV file: {err}") from None
    frame.columns = [str(c).strip() for c in frame.columns]
    if frame.isna().any(axis=None):
        _check_field_counts(source, len(header))
    return frame


def _check_header(
    source: TextSource, header: list[str], required: Sequence[str], case_insensitive: bool
) -> None:
    norm = str.lower if case_insensitive else str
    wanted = {norm(c) for c in required}
    seen: dict[str, str] = {}
    for name in header:
        key = norm(name)
        if key in wanted and key in seen:
            raise DataFormatError(
                source.path, f"columns {seen[key]!r} and {name!r} name the same field "
                f"{key!r}{' (column names are case-insensitive)' if case_insensitive else ''}",
            )  # fmt: skip
        seen[key] = name
    missing = [c for c in required if norm(c) not in seen]
    if missing:
        raise DataFormatError(source.path, f"missing column(s) {missing}; header has {header}")


def _check_first_row(source: TextSource, first: tuple[int, bytes], expected: int) -> None:
    """pandas takes surplus fields of the first data row as an index: count them here."""
    number, line = first
    fields = next(csv.reader([line.decode("utf-8", "replace")]))
    if len(fields) != expected:
        raise DataFormatError(
            source.path, f"expected {expected} comma-separated fields, found {len(fields)}", number
        )


def _check_field_counts(source: TextSource, expected: int) -> None:
    """A short line leaves NaNs that pandas does not report: find it (only when one exists)."""
    lines = pd.Series([line.decode("utf-8", "replace") for line in source.lines()])
    used = lines.str.strip().str.len() > 0
    counts = lines.str.count(",") + 1
    bad = used & (counts != expected)
    if bad.any():
        at = int(np.argmax(bad.to_numpy()))
        raise DataFormatError(
            source.path, f"expected {expected} comma-separated fields, found {counts[at]}", at + 1
        )


def numeric_columns(source: TextSource, frame: pd.DataFrame, columns: Iterable[str]) -> None:
    """Convert ``columns`` of a CSV-read frame to float64 in place; a non-number is an error."""
    for column in columns:
        values = pd.to_numeric(frame[column], errors="coerce")
        bad = (values.isna() & frame[column].notna()).to_numpy()
        if bad.any():
            row = int(np.argmax(bad))
            raise source.error(
                f"field {column}: expected a number, found {frame[column].iloc[row]!r}",
                int(frame.index[row]),
            )
        frame[column] = values.astype(np.float64)
