"""The ``quavmj`` command, one module per command (``quavmj.cli.<name>``, each with ``add_cli``), the
parser and entry point in :mod:`quavmj.cli.entry`, the error contract in :mod:`quavmj.cli.errors`."""

from quavmj.cli.entry import main

__all__ = ["main"]
