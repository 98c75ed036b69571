"""The ``safecast`` command line."""

from safecast.cli.main import main

__all__ = ["main"]
