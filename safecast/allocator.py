"""glibc malloc settings for CPU training: keep freed memory for the next tensor.

By default glibc's malloc serves every block above its mmap threshold (128 KiB, growing to at
most 32 MiB) with fresh pages from the system and returns them when freed, and trims the heap
top. A training step allocates and frees the same large activations every step, so each one
page-faults its memory in again. With the threshold at 1 GiB, no trimming and a 256 MiB top pad,
freed blocks stay in the heap and are reused: the SUMO training step was 1.2x faster on this
project's 2-core machine (the README's Benchmarks). Peak memory is unchanged; memory freed after
the peak is not given back to the system until the process ends. There is no library for this
(jemalloc/tcmalloc need ``LD_PRELOAD`` before the interpreter starts); ``mallopt`` is glibc's
own interface.
"""

from __future__ import annotations

import ctypes
import logging
import sys

log = logging.getLogger(__name__)

M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3
"""``mallopt`` parameter codes (``malloc.h``)."""
SETTINGS = ((M_MMAP_THRESHOLD, 1 << 30), (M_TRIM_THRESHOLD, 2**31 - 1), (M_TOP_PAD, 1 << 28))


def keep_freed_memory() -> bool:
    """Apply ``SETTINGS`` to the process's malloc; True where it did (Linux with glibc), False
    elsewhere (logged at debug level: the settings are a speed-up, nothing depends on them)."""
    if not sys.platform.startswith("linux"):
        log.debug("malloc settings skipped: not Linux")
        return False
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        log.debug("malloc settings skipped: no glibc mallopt")
        return False
    applied = all(mallopt(code, value) == 1 for code, value in SETTINGS)
    log.debug("malloc settings %s", "applied" if applied else "refused")
    return applied
