"""Monte-Carlo and parameter sweeps: ``quavmj sweep SWEEP.toml --out DIR``.

The sweep file (schema: :mod:`quavmj.studies.sweep_spec`) is validated and expanded into
fully resolved scenarios before anything runs; each run is keyed by the hash of
its resolved scenario. Runs execute on a backend (:mod:`quavmj.studies.sweep_backends`: a local
process pool, or Ray), and each finished run is appended to ``DIR/rows.jsonl``
(fsynced) and ``DIR/results.parquet`` is rewritten atomically, so re-running the
same command resumes where a killed or interrupted sweep stopped. At the end:
``aggregate.csv`` / ``aggregate.md`` and one plot per swept parameter.

Outputs in DIR: ``sweep.toml`` (the sweep as resolved), ``rows.jsonl``,
``results.parquet`` (one row per run: key, varied parameters, seed, sample,
status, message, metrics), ``aggregate.csv``, ``aggregate.md``, ``plot_*.png``
(each headline metric vs each grid axis; transmission rate vs tracking error),
``runs/<key>/`` (only with ``keep_runs``).
"""

from __future__ import annotations

import argparse
import dataclasses
import errno
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import tomli_w

from quavmj.config.schema import ConfigError
from quavmj.outputs.run_lock import SWEEP_DIR, claim_definition_dir, release_dir
from quavmj.studies.sweep_results import (
    Journal,
    aggregate,
    plot_parameter,
    plot_tradeoff,
    write_aggregate,
    write_parquet,
)
from quavmj.studies.sweep_spec import PlannedRun, SweepSpec, load_sweep, metric_names, plan_runs

__all__ = ["sweep", "SweepResult", "add_cli", "HEADLINE"]

#: Metrics plotted against each swept parameter (those present in the sweep's metrics).
HEADLINE = ("max_track_err.max", "rate_att.agent1", "rate_p.agent1", "min_margin.att1.min")

BASE_COLUMNS = ("key", "seed", "sample", "status", "message")


@dataclass
class SweepResult:
    """What a sweep call did: the rows of the plan that are done (old and new) and the counts."""

    out_dir: Path
    spec: SweepSpec
    rows: list[dict]
    planned: int
    executed: int
    skipped: int
    interrupted: bool = False
    counts: dict[str, int] = field(default_factory=dict)
    startup_s: float = 0.0

    @property
    def failed(self) -> int:
        return sum(v for k, v in self.counts.items() if k not in ("ok", "violated"))


def _flat_row(run: PlannedRun, result: dict) -> dict:
    row = {"key": run.key, **run.params, "seed": run.seed, "sample": run.sample,
           "status": result["status"], "message": result["message"]}  # fmt: skip
    row.update(dict.fromkeys(metric_names(int(run.scenario["agents"]["n"]))))  # a failed run: every metric None
    row.update(result.get("metrics") or {})
    return row


def sweep(
    source: str | Path | dict | SweepSpec,
    out_dir: str | Path,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    keep_runs: bool = False,
    progress: Callable[[dict, int, int], None] | None = None,
    *,
    limit: int | None = None,
    duration: float | None = None,
    runtime_env: dict | None = None,
    force: bool = False,
) -> SweepResult:
    """Run (or resume) a sweep and write its tables into ``out_dir``.

    Args:
        source: a sweep TOML path, a sweep table or a SweepSpec.
        backend: ``"local"`` (process pool, ``workers`` processes, default all cores) or ``"ray"``
            (local Ray with ``num_cpus=workers``, or the cluster at ``address``).
        keep_runs: also write each run's own directory ``runs/<key>/``.
        progress: called after each finished run with (row, runs finished now, runs to do now).
        limit: run only the first ``limit`` runs of the plan (small versions of a study).
        duration: override every run's duration [s] (part of each run's key).
        force: start afresh in a directory that holds another sweep (its outputs are removed);
            without it such a directory is refused. The same sweep resumes either way.

    Raises:
        ConfigError / ValueError: a bad sweep file or option, before anything runs.
        OutputDirError: ``out_dir`` is not a sweep directory, holds another sweep (without
            ``force``), or another process is writing into it (RunDirLocked, naming its pid).
        KeyboardInterrupt: after the finished rows are written and pending runs cancelled.
    """
    spec = source if isinstance(source, SweepSpec) else load_sweep(source)
    if duration is not None:
        if not duration > 0:
            raise ConfigError("--duration", f"must be > 0 s, got {duration}")
        spec = dataclasses.replace(spec, duration=float(duration))
    if limit is not None and limit < 1:
        raise ConfigError("--limit", f"must be >= 1, got {limit}")
    if workers is not None and workers < 1:
        raise ConfigError("--workers", f"must be >= 1, got {workers}")
    plan = plan_runs(spec, limit)
    table = spec.to_table()
    header = f"# quavmj sweep, resolved ({len(plan)} runs{'' if limit is None else f', --limit {limit}'}).\n"
    # held until the sweep's last file is written: a second sweep into DIR exits 2 naming this one
    out = claim_definition_dir(Path(out_dir), SWEEP_DIR, header + tomli_w.dumps(table), force)
    try:
        return _sweep_locked(spec, plan, out, backend, workers, address, keep_runs, progress, runtime_env)
    finally:
        release_dir(out)


def _sweep_locked(spec: SweepSpec, plan: list[PlannedRun], out: Path, backend: str, workers: int | None,
                  address: str | None, keep_runs: bool, progress: Callable[[dict, int, int], None] | None,
                  runtime_env: dict | None) -> SweepResult:
    """The body of :func:`sweep`, in a directory it holds."""
    from quavmj.studies.sweep_backends import make_backend

    n_agents = int(plan[0].scenario["agents"]["n"]) if plan else 4
    metrics = list(spec.metrics or metric_names(n_agents))
    param_cols: list[str] = []
    for r in plan:
        param_cols += [c for c in r.params if c not in param_cols]
    columns = ["key", *param_cols, *BASE_COLUMNS[1:], *metrics]

    journal = Journal(out / "rows.jsonl")
    by_key = {r.key: r for r in plan}
    todo = [r for r in plan if r.key not in journal.rows]
    skipped = len(plan) - len(todo)

    def current_rows() -> list[dict]:
        return [journal.rows[r.key] for r in plan if r.key in journal.rows]

    executed, interrupted, startup = 0, False, 0.0
    stopped: str | None = None  # a full disk: what the run said
    if todo:
        engine = make_backend(backend, workers, address, runtime_env)
        startup = getattr(engine, "startup_s", 0.0)
        tasks = [(r.scenario, r.key, str(out / "runs" / r.key) if keep_runs else None) for r in todo]
        completed = False
        try:
            for result in engine.run(tasks):
                if result.get("environment"):  # not the run's result: not journalled, redone on resume
                    stopped = result["environment"]
                    break
                run = by_key[result["key"]]
                row = _flat_row(run, result)
                journal.append(row)
                executed += 1
                write_parquet(out / "results.parquet", current_rows(), columns)
                if progress is not None:
                    progress(row, executed, len(todo))
            completed = stopped is None
        except KeyboardInterrupt:
            interrupted = True
        finally:
            engine.close(cancel=not completed)
            journal.close()
    if stopped is not None:
        try:  # what is done, if the disk takes it; the message below is the one that matters
            _write_tables(spec, out, current_rows(), columns, metrics)
        except OSError:
            pass
        raise OSError(errno.ENOSPC, f"{stopped}: free some space and re-run the same command to resume "
                                    f"({len(journal.rows)} of {len(plan)} runs are done)")
    rows = current_rows()
    _write_tables(spec, out, rows, columns, metrics)
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    result = SweepResult(out, spec, rows, len(plan), executed, skipped, interrupted, counts, startup)
    if interrupted:
        raise KeyboardInterrupt
    return result


def _write_tables(spec: SweepSpec, out: Path, rows: list[dict], columns: list[str], metrics: list[str]) -> None:
    """results.parquet, the aggregate and the plots of ``rows``."""
    write_parquet(out / "results.parquet", rows, columns)
    groups = {g.name: list(g.paths) for g in spec.grid}
    write_aggregate(out, aggregate(rows, metrics, groups), rows)
    plotted = [m for m in HEADLINE if m in metrics] or metrics[:3]
    for name, cols in groups.items():
        plot_parameter(out, name, cols, rows, plotted)
    if "max_track_err.max" in metrics and "rate_att.agent1" in metrics:
        first = next(iter(groups.values()), None)
        plot_tradeoff(out, rows, "max_track_err.max", "rate_att.agent1", first)


# --------------------------------------------------------------------------------------------
# CLI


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
    spec = load_sweep(args.sweep)
    if args.duration is not None:
        spec = dataclasses.replace(spec, duration=args.duration)
    plan_size = len(plan_runs(spec, args.limit))
    tick, close = _bar(plan_size, args.quiet)
    start = time.perf_counter()
    try:
        res = sweep(spec, args.out, backend=args.backend, workers=args.workers, address=args.address,
                    keep_runs=args.keep_runs, progress=tick, limit=args.limit, force=args.force)  # fmt: skip
    finally:
        close()
    if not args.quiet:
        status = ", ".join(f"{k} {v}" for k, v in sorted(res.counts.items()))
        print(f"{res.spec.name}: {res.planned} runs ({res.executed} run now, {res.skipped} already done) "
              f"in {time.perf_counter() - start:.1f} s on {args.backend}: {status}")  # fmt: skip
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
