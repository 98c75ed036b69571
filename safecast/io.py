"""Shared file helpers: atomic writes and the one cache folder."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

PART_SUFFIX = ".part"
"""Suffix of the temporary files of :func:`atomic_path` (a killed writer leaves them behind)."""


@contextmanager
def atomic_path(target: Path) -> Iterator[Path]:
    """A private temporary path beside ``target`` to write to; it replaces ``target`` when the
    block ends and is deleted when the block raises, so no reader ever sees a partial file
    under the trusted name, even with several processes writing the same target."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f"{target.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}{PART_SUFFIX}")
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(target: Path, text: str) -> Path:
    """Write ``text`` to ``target`` atomically (:func:`atomic_path`)."""
    with atomic_path(target) as tmp:
        tmp.write_text(text)
    return target


def cache_root() -> Path:
    """Where every cache lives: ``$SAFECAST_CACHE``, else ``$XDG_CACHE_HOME/safecast``
    (``~/.cache/safecast``); preprocessed samples and simulations have sub-folders in it."""
    root = os.environ.get("SAFECAST_CACHE")
    if root:
        return Path(root)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "safecast"
