"""Monte-Carlo and parameter sweeps: ``quavmj sweep SWEEP.toml --out DIR``.

The sweep file (schema: :mod:`quavmj.studies.sweep.spec`) is validated and expanded into
fully resolved scenarios before anything runs; each run is keyed by the hash of
its resolved scenario. Runs execute on a backend (:mod:`quavmj.processes.backends`: a local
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

import dataclasses
import errno
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import tomli_w

from quavmj.config.schema import ConfigError
from quavmj.outputs.rundir.lock import SWEEP_DIR, claim_definition_dir, release_dir
from quavmj.studies.sweep.metrics import flatten_summary
from quavmj.studies.sweep.results import (
    Journal,
    aggregate,
    plot_parameter,
    plot_tradeoff,
    write_aggregate,
    write_parquet,
)
from quavmj.studies.sweep.spec import PlannedRun, SweepSpec, load_sweep, metric_names, plan_runs

__all__ = ["sweep", "SweepResult", "HEADLINE"]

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
        """Runs that ended in neither ``ok`` nor ``violated``: diverged, or failed (the run raised, its worker
        died)."""
        return sum(v for k, v in self.counts.items() if k not in ("ok", "violated"))


def _flat_row(run: PlannedRun, result: dict) -> dict:
    row = {"key": run.key, **run.params, "seed": run.seed, "sample": run.sample,
           "status": result["status"], "message": result["message"]}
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
    from quavmj.processes.backends import make_backend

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
        tasks = [(r.scenario, r.key, str(out / "runs" / r.key) if keep_runs else None, flatten_summary) for r in todo]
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


