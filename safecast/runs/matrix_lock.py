"""The lock that keeps a second matrix off a matrix folder while one runs (``<root>/.lock``,
through ``filelock``), in a module that loads neither Lightning nor torch."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from filelock import FileLock, Timeout

from safecast.core.errors import ConfigError


@contextmanager
def root_lock(root: Path) -> Iterator[None]:
    """Hold ``<root>/.lock`` while a matrix runs, so that two matrices never train the same
    cell at once: a root another matrix holds is a ``ConfigError`` naming it. The operating
    system drops the lock with the process that held it, however it ended (a killed matrix
    leaves a file that blocks nothing)."""
    root.mkdir(parents=True, exist_ok=True)
    path = root / ".lock"
    try:
        held = FileLock(path, timeout=0).acquire()
    except Timeout:
        raise ConfigError(
            f"matrix {root} is in use by another matrix (it holds {path}): wait for it to "
            "finish, or give another --root"
        ) from None
    with held:
        yield
