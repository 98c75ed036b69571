"""``python -m safecast.cli``: the ``safecast`` command."""

from safecast.cli.main import module_main

module_main()
