"""``python -m safecast.cli``: the ``safecast`` command."""

from safecast.cli.main import main

main()
