"""Errors and drop accounting shared by every reader."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from safecast.core.errors import DataFormatError

__all__ = ["DataFormatError", "DropReport", "log"]

log = logging.getLogger("safecast.data")


@dataclass
class DropReport:
    """Rows a reader dropped, counted per reason, so no row disappears silently.

    ``flagged`` counts rows that were kept with one field set to "unknown" (e.g. a lane id that
    is no lane of its road becomes lane -1): not lost, but not as the file says either.
    """

    source: str
    total_rows: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    flagged: dict[str, int] = field(default_factory=dict)

    def drop(self, reason: str, count: int) -> None:
        if count:
            self.dropped[reason] = self.dropped.get(reason, 0) + int(count)
            log.warning("%s: dropped %d row(s): %s", self.source, count, reason)

    def flag(self, reason: str, count: int) -> None:
        if count:
            self.flagged[reason] = self.flagged.get(reason, 0) + int(count)
            log.warning("%s: kept %d row(s) with %s", self.source, count, reason)

    @property
    def kept_rows(self) -> int:
        return self.total_rows - sum(self.dropped.values())

    def to_dict(self) -> dict[str, object]:
        return {
            "source": self.source,
            "total_rows": self.total_rows,
            "dropped": self.dropped,
            "flagged": self.flagged,
        }

    @classmethod
    def from_dict(cls, data: dict) -> DropReport:
        return cls(
            source=str(data["source"]),
            total_rows=int(data["total_rows"]),
            dropped=dict(data.get("dropped", {})),
            flagged=dict(data.get("flagged", {})),
        )

    def summary(self) -> str:
        """One line: how many rows were dropped (and flagged), by reason."""
        text = f"{sum(self.dropped.values())} of {self.total_rows} row(s) dropped"
        if self.dropped:
            text += " (" + "; ".join(f"{r}: {n}" for r, n in self.dropped.items()) + ")"
        if self.flagged:
            text += "; kept with " + "; ".join(f"{r}: {n}" for r, n in self.flagged.items())
        return text

    def require_rows(self, kept: int) -> None:
        """A file with no usable row left is an error, not an empty recording."""
        if kept == 0:
            raise DataFormatError(self.source, f"no usable rows: {self.summary()}")
