"""``quavmj scenario keys``: every scenario key, generated from the dataclasses."""

from __future__ import annotations

import argparse
from pathlib import Path

from quavmj.cli.errors import CliError


def cmd_scenario_keys(args: argparse.Namespace) -> int:
    """``quavmj scenario keys``: the key table as markdown on stdout, or written into the file ``--update``
    names."""
    from quavmj.config import reference

    if args.update is None:
        print(reference.markdown(), end="")
        return 0
    try:
        changed = reference.update_readme(args.update)
    except (OSError, ValueError) as err:
        raise CliError(f"--update: {err}") from None
    print(f"{args.update}: {'updated' if changed else 'up to date'}")
    return 0


def add_cli(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``quavmj scenario`` (registered by :mod:`quavmj.cli.entry`)."""
    what = parser.add_subparsers(dest="what", required=True, metavar="WHAT")
    k = what.add_parser("keys", help="every scenario key with its type, default, unit and meaning, and the "
                                     "allowed kinds (Markdown, generated from the dataclasses)")
    k.add_argument("--update", type=Path, metavar="PAGE", nargs="?", const=Path("docs/scenario.md"), default=None,
                   help="rewrite the generated block of this page instead of printing (default docs/scenario.md, "
                        "from the repository root)")
    k.set_defaults(func=cmd_scenario_keys)
