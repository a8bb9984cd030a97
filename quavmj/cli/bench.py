"""``quavmj bench``: speed against bare MuJoCo, measured in one process."""

from __future__ import annotations

import json
from pathlib import Path

from quavmj.bench.rows import QUICK_SIZES, SIZES, machine, run_bench
from quavmj.config.schema import ConfigError


def add_cli(parser) -> None:
    """Arguments of ``quavmj bench`` (registered by :mod:`quavmj.cli.entry`)."""
    parser.add_argument("--sizes", type=int, nargs="+", default=None,
                        help="numbers of agents (default 4 16 64 256; with --quick 4 64)")
    parser.add_argument("--repeats", type=int, default=None,
                        help="timed repetitions per row; the median is shown (default 3; with --quick 1)")
    parser.add_argument("--quick", action="store_true",
                        help="a minute's check: 1/8 of the default durations, N = 4 and 64 unless --sizes, one "
                             "repeat unless --repeats, no environment rows")
    parser.add_argument("--json", type=Path, default=None, help="also write the report as JSON")
    parser.add_argument("--quiet", action="store_true", help="print nothing (with --json: only the file)")
    parser.add_argument("--envs", action="store_true",
                        help="only the environment (steps/s) and video (frames/s) rows (row (g))")
    parser.add_argument("--cold", action="store_true",
                        help="compile seconds per case, each in a fresh process on a fresh kernel cache: the first "
                             "paper run, then each realism combination after the first (quavmj.bench.cold)")
    parser.add_argument("--cases", nargs="+", default=None, metavar="CASE",
                        help="with --cold: only these cases (paper sensors network radio rotors aerodynamics "
                             "collisions)")
    parser.add_argument("--study", action="store_true",
                        help="with --cold: also the quick robustness study on a fresh cache, cold then warm (minutes)")
    parser.set_defaults(func=_cli)


def _cli(args) -> int:
    from quavmj.outputs.rundir.files import write_atomic

    if args.sizes is None:
        args.sizes = list(QUICK_SIZES if args.quick else SIZES)
    if args.repeats is None:
        args.repeats = 1 if args.quick else 3
    if any(n < 1 for n in args.sizes):
        raise ConfigError("--sizes", f"every N must be >= 1, got {args.sizes}")
    if args.repeats < 1:
        raise ConfigError("--repeats", f"must be >= 1, got {args.repeats}")
    # flushed line by line: piped into a file or `tee`, the table appears as each row is measured
    log = (lambda s: None) if args.quiet else (lambda s: print(s, flush=True))
    if args.cold:
        from quavmj.bench import cold

        known = dict(cold.CASES)
        names = args.cases or list(known)
        unknown = [c for c in names if c not in known]
        if unknown:
            raise ConfigError("--cases", f"unknown case(s) {unknown}; choose from {list(known)}")
        report = {"machine": machine(), **cold.run_cold(tuple((c, known[c]) for c in names), study=args.study,
                                                         repeat_warm=args.study, log=log)}
    elif args.envs:
        from quavmj.bench.env_timing import run_env_rows

        report = {"machine": machine(), "envs": run_env_rows(log, args.repeats)}
    else:
        report = run_bench(args.sizes, args.repeats, args.quick, log=log)
    if args.json is not None:
        write_atomic(args.json, json.dumps(report, indent=2) + "\n")
    return 0


