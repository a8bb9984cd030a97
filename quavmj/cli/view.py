"""``quavmj view``: open a run's recording in the rerun viewer."""

from __future__ import annotations

import argparse
from pathlib import Path

from quavmj.cli.errors import CliError


def cmd_view(args: argparse.Namespace) -> int:
    """``quavmj view``: open ``DIR/recording.rrd`` (or an ``.rrd`` file) in the rerun viewer; a one-line
    error if there is none."""
    path = Path(args.dir)
    if not path.exists():
        raise CliError(f"view: no such directory: {path}")
    recording = path if path.suffix == ".rrd" else path / "recording.rrd"
    if not recording.is_file():
        raise CliError(f"view: no recording at {recording} (run with --record)")
    from quavmj.outputs.rerun.recorder import view

    view(path)
    return 0


def add_cli(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``quavmj view`` (registered by :mod:`quavmj.cli.entry`)."""
    parser.add_argument("dir", type=Path, help="a run directory written with --record (or a .rrd file)")
    parser.set_defaults(func=cmd_view)
