"""User-facing errors: a wrong setting or command-line value, or a file that is not what its
format says, printed as one clear line."""

from __future__ import annotations

from pathlib import Path


class ConfigError(ValueError):
    """A setting is out of its allowed range or contradicts another; the message names it."""


def require(ok: bool, setting: str, value: object, allowed: str) -> None:
    """Raise :class:`ConfigError` naming ``setting``, its ``value`` and the ``allowed`` range."""
    if not ok:
        raise ConfigError(f"{setting} = {value!r} is not allowed: expected {allowed}")


class TrainingError(RuntimeError):
    """Training cannot go on (e.g. a non-finite loss); the message names the batch's samples."""


class DataFormatError(ValueError):
    """A source file does not have the published layout; the message names file, line/field."""

    def __init__(self, path: Path | str, what: str, line: int | None = None) -> None:
        where = f"{path}" if line is None else f"{path}, line {line}"
        super().__init__(f"{where}: {what}")
        self.path = Path(path)
        self.line = line
