"""One line a user reads, from rank zero only: INFO on the ``safecast.training`` logger, which the
command line shows by default (other libraries' INFO lines only with ``--verbose``)."""

from __future__ import annotations

import logging

from lightning.fabric.utilities.rank_zero import rank_zero_only

log = logging.getLogger("safecast.training")


@rank_zero_only
def note(message: str) -> None:
    """Log ``message`` (rank zero only)."""
    log.info(message)
