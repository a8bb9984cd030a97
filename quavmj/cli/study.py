"""``quavmj study robustness --out DIR``: the robustness atlas (resumable)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from quavmj.studies.robustness.atlas import study


def cmd_study(args: argparse.Namespace) -> int:
    """``quavmj study``: run the robustness study (a tqdm bar per bisection round); on Ctrl-C the finished
    runs are kept and the process exits 130 at once."""
    bar = None
    tick = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(desc="round 0", unit="run", leave=False, dynamic_ncols=True)

        def tick(done: int, todo: int, round_: int) -> None:
            if bar.total != todo or bar.desc != f"round {round_}":
                bar.reset(total=todo)
                bar.set_description_str(f"round {round_}")
            bar.update(1)

    try:
        res = study(args.file, args.out, quick=args.quick, backend=args.backend, workers=args.workers,
                    address=args.address, progress=tick, force=args.force)
    except KeyboardInterrupt as err:
        if bar is not None:
            bar.close()
        why = f" by {err}" if str(err).startswith("SIG") else ""
        print(f"quavmj: interrupted{why}; the finished runs are kept (re-run the same command to resume)",
              file=sys.stderr)
        sys.stdout.flush()
        sys.stderr.flush()
        # Everything is written and fsynced: skip the interpreter's teardown, which with numba, LLVM and
        # MuJoCo loaded took 7-9 s here under load (the 5 s stop of issue 33).
        os._exit(130)
    finally:
        if bar is not None:
            bar.close()
    if not args.quiet:
        status = ", ".join(f"{k} {v}" for k, v in sorted(res.counts.items()))
        print(f"{res.spec.name}: {len(res.rows)} cells, {res.runs} runs ({res.executed} run now), "
              f"{res.rounds} bisection rounds, {res.wall_s:.0f} s on {res.workers} {args.backend} workers: {status}")
        print(f"wrote {res.out_dir}/robustness.md (and results.parquet, figures)")
    return 0


def add_cli(parser: argparse.ArgumentParser) -> None:
    """Register ``quavmj study`` (found by quavmj.cli)."""
    parser.add_argument("name", choices=["robustness"], help="which study: robustness (the atlas of breaking points)")
    parser.add_argument("--out", type=Path, required=True, help="output directory (re-run the same command to resume)")
    parser.add_argument("--file", type=Path, default=None,
                        help="the study file (default: the shipped experiments/robustness.toml)")
    parser.add_argument("--quick", action="store_true", help="the quick form: 3 seeds, 4 values per axis, 10 s runs")
    parser.add_argument("--backend", choices=["local", "ray"], default="local",
                        help="local (a process pool, the default) or ray (pip install 'quavmj[ray]')")
    parser.add_argument("--workers", type=int, default=None, help="parallel runs (default: all cores)")
    parser.add_argument("--address", default=None, help="Ray cluster address (auto, HOST:6379, ray://HOST:10001)")
    parser.add_argument("--force", action="store_true", help="start afresh in a directory holding another study")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    parser.set_defaults(func=cmd_study)


