"""``quavmj reproduce``: the paper's figures 3-19, Table 1 and the errata report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from quavmj.studies.paper.experiments import ERRATA, MAIN
from quavmj.studies.paper.reproduce import reproduce


def _cmd(args: argparse.Namespace) -> int:
    from quavmj.cli.progress import progress_bar

    n = len(MAIN) + (len(ERRATA) if args.errata else 0)
    tick, close = progress_bar(n, args.quiet, "reproduce")
    try:
        res = reproduce(args.out, errata=args.errata, duration=args.duration, workers=args.workers,
                        progress=tick, force=args.force)
    finally:
        close()
    if not args.quiet:
        for c in res.claims:
            print(f"{c.verdict:>14}  {c.claim}")
        for o in res.errata:
            print(f"{'errata':>14}  {o.name}: {o.outcome}")
        print(f"{len(res.summaries)} runs in {res.wall_s:.1f} s; wrote {res.out_dir}/report.md", file=sys.stdout)
    return 0


def add_cli(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``quavmj reproduce`` (registered by ``quavmj.cli``)."""
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--errata", action="store_true", help="also run the literal readings of controllers/README.md §13 (errata.md)")
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds per run (default 40)")
    parser.add_argument("--workers", type=int, default=2, help="simulation processes (default 2)")
    parser.add_argument("--force", action="store_true", help="write into an existing non-empty directory")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    parser.set_defaults(func=_cmd)


