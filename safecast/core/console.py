"""The one rich console the commands print to: as wide as the terminal, and as wide as its
content when the output goes to a file or a pipe, so that a table is never cut to 80 columns."""

from __future__ import annotations

import sys

from rich.console import Console

PIPED_WIDTH = 1000
"""The console's width when stdout is no terminal (rich's default there is 80)."""

console = Console(width=None if sys.stdout.isatty() else PIPED_WIDTH)
