"""What ``--ckpt_path last`` names, in one place for every command that resumes or scores the
last checkpoint (``fit``, ``test``, ``validate``, ``predict``, ``run``, a matrix cell): the
newest ``last*.ckpt`` of the run's checkpoint folders."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from safecast.core.errors import ConfigError
from safecast.training.notes import note


def newest_last(folders: Iterable[Path]) -> Path | None:
    """The newest ``last*.ckpt`` in ``folders``, or None."""
    found = [p for folder in folders for p in folder.glob("last*.ckpt")]
    return max(found, key=lambda p: p.stat().st_mtime) if found else None


def resolve_last(folders: Iterable[Path], fresh_start: bool) -> str | None:
    """``--ckpt_path last`` in the checkpoint ``folders``: the newest ``last*.ckpt``, noted.
    Without one, a run that trains (``fresh_start``) starts fresh, saying so, and any other
    command stops with a ``ConfigError`` naming the folders."""
    folders = sorted(set(folders))
    newest = newest_last(folders)
    if newest:
        note(f"--ckpt_path last: {newest}")
        return str(newest)
    where = ", ".join(map(str, folders)) or "no ModelCheckpoint folder configured"
    if fresh_start:
        note(f"--ckpt_path last: no last checkpoint in {where}; starting fresh")
        return None
    raise ConfigError(f"--ckpt_path last: no last*.ckpt in {where}")
