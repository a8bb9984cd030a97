"""``quavmj compare``: the paper's controller beside the SE(3) and PID baselines."""

from __future__ import annotations

import argparse
from pathlib import Path

from quavmj.studies.paper.compare import compare


def add_cli(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``quavmj compare`` (registered by :mod:`quavmj.cli.entry`)."""
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--duration", type=float, help="simulated seconds per run (default: the paper's 40)")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--force", action="store_true", help="write into an existing non-empty directory")
    parser.set_defaults(func=_cmd)


def _cmd(args: argparse.Namespace) -> int:
    from quavmj.config.schema import ConfigError

    if args.workers < 1:
        raise ConfigError("workers", f"must be an integer >= 1, got {args.workers}")
    rows = compare(args.out, duration=args.duration, workers=args.workers, force=args.force)
    print((args.out / "compare.md").read_text())
    return 0 if all(m["status"] in ("ok", "diverged") for m in rows.values()) else 1


