"""``quavmj sweep SWEEP.toml --out DIR``: a Monte-Carlo or parameter sweep."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from quavmj.studies.sweep.runner import sweep
from quavmj.studies.sweep.spec import load_sweep, plan_runs


def _bar(total: int, quiet: bool):
    """A tqdm bar of runs on a terminal (done / failed / remaining, ETA); nothing otherwise."""
    if quiet or not sys.stderr.isatty() or total == 0:
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=total, desc="sweep", unit="run", leave=False, dynamic_ncols=True)
    failed = [0]

    def tick(row: dict, done: int, todo: int) -> None:
        if row["status"] not in ("ok", "violated"):
            failed[0] += 1
        bar.set_postfix_str(f"done {done - failed[0]}, failed {failed[0]}, remaining {todo - done}", refresh=False)
        bar.update(1)

    return tick, bar.close


def cmd_sweep(args: argparse.Namespace) -> int:
    """``quavmj sweep``: run the sweep file's plan into ``--out`` (finished runs are skipped) and print the
    status counts."""
    spec = load_sweep(args.sweep)
    if args.duration is not None:
        spec = dataclasses.replace(spec, duration=args.duration)
    plan_size = len(plan_runs(spec, args.limit))
    tick, close = _bar(plan_size, args.quiet)
    start = time.perf_counter()
    try:
        res = sweep(spec, args.out, backend=args.backend, workers=args.workers, address=args.address,
                    keep_runs=args.keep_runs, progress=tick, limit=args.limit, force=args.force)
    finally:
        close()
    if not args.quiet:
        status = ", ".join(f"{k} {v}" for k, v in sorted(res.counts.items()))
        print(f"{res.spec.name}: {res.planned} runs ({res.executed} run now, {res.skipped} already done) "
              f"in {time.perf_counter() - start:.1f} s on {args.backend}: {status}")
        print(f"wrote {res.out_dir}/ (results.parquet, aggregate.csv, aggregate.md, plots)")
    return 0


def add_cli(parser: argparse.ArgumentParser) -> None:
    """Register ``quavmj sweep`` (found by quavmj.cli)."""
    parser.add_argument("sweep", type=Path, help="the sweep TOML file")
    parser.add_argument("--out", type=Path, required=True, help="output directory (re-run the same command to resume)")
    parser.add_argument("--backend", choices=["local", "ray"], default="local",
                        help="where the runs execute: local (a process pool, the default) or ray (needs the ray "
                             "extra: pip install 'quavmj[ray]')")
    parser.add_argument("--workers", type=int, default=None, help="parallel runs (default: all cores)")
    parser.add_argument("--address", default=None, help="Ray cluster address (auto, HOST:6379, ray://HOST:10001)")
    parser.add_argument("--keep-runs", action="store_true", help="also write each run's directory DIR/runs/<key>/")
    parser.add_argument("--limit", type=int, default=None, help="run only the first N runs of the plan")
    parser.add_argument("--duration", type=float, default=None, help="override every run's duration [s]")
    parser.add_argument("--force", action="store_true",
                        help="start afresh in a directory that holds another sweep (its results are removed)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    parser.set_defaults(func=cmd_sweep)


