"""User-facing errors: a wrong setting or command-line value, printed as one clear line."""

from __future__ import annotations


class ConfigError(ValueError):
    """A setting is out of its allowed range or contradicts another; the message names it."""


def require(ok: bool, setting: str, value: object, allowed: str) -> None:
    """Raise :class:`ConfigError` naming ``setting``, its ``value`` and the ``allowed`` range."""
    if not ok:
        raise ConfigError(f"{setting} = {value!r} is not allowed: expected {allowed}")


class TrainingError(RuntimeError):
    """Training cannot go on (e.g. a non-finite loss); the message names the batch's samples."""
