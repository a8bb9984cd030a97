"""The robustness atlas: ``quavmj study robustness --out DIR`` (``experiments/robustness.toml``).

For every controller, one axis at a time from the base scenario and on crossed grids, every
cell over the same seeds; then the breaking point of each verdict (constraints, tracking,
stability: :mod:`quavmj.studies.robustness.verdicts`) bisected (:mod:`quavmj.studies.robustness.breaking_point`)
in rounds: a round tests, for every (controller, axis) pair, the next value of each verdict whose
bracket is still wider than asked (up to three values, every seed at each; a run's three verdicts
all come from the one run), every pair's values of a round running in parallel. A run is
keyed by the hash of its resolved scenario and journalled in ``DIR/rows.jsonl`` (fsynced) when it
finishes, so re-running the same command resumes: the rounds are a function of the rows, so they
replay to the same values and only the missing runs execute. A cell the scenario rejects is a
``rejected`` row (listed in the report); the rest of the study goes on.

Outputs in DIR: ``study.toml`` (the study as resolved), ``rows.jsonl`` (one result per run),
``results.parquet`` (one row per cell: part, controller, axis values, seed, round, status, the
run's metrics, :mod:`quavmj.studies.robustness.metrics`, and its three verdicts ``holds_*``), ``sessions.jsonl`` (each invocation's
wall time, runs and workers), ``robustness.md`` and ``fig_*.png`` (:mod:`quavmj.studies.robustness.report`).
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import threading
import time
from pathlib import Path
from typing import Callable

import tomli_w

from quavmj.config.scenario import scenario_hash, scenario_table
from quavmj.config.schema import ConfigError
from quavmj.outputs.rundir.lock import STUDY_DIR, claim_definition_dir, release_dir
from quavmj.studies.robustness import breaking_point as bp
from quavmj.studies.robustness.cells import Cell, cell_scenario
from quavmj.studies.robustness.metrics import COLUMNS, row_metrics
from quavmj.studies.robustness.outcome import StudyResult, log_session
from quavmj.studies.robustness.spec import StudySpec, load_study
from quavmj.studies.robustness.verdicts import VERDICTS, verdicts
from quavmj.studies.sweep.results import Journal, write_parquet

__all__ = ["study", "StudyResult", "grid_cells", "bisection_cells", "default_study_file"]

CELL_COLUMNS = ("part", "controller", "axis", "x", "axis2", "y", "seed", "round", "key", "status", "message", *VERDICTS)


def default_study_file() -> Path:
    """The shipped ``experiments/robustness.toml``."""
    from importlib.resources import files

    return Path(str(files("quavmj.experiments") / "robustness.toml"))


def grid_cells(spec: StudySpec) -> list[Cell]:
    """Round 0: every axis value and every crossed pair, for every controller and seed."""
    cells = []
    for axis in spec.axes:
        for v in axis.values:
            for c in [c for c in spec.controllers if axis.runs(c.name)]:
                cells += [Cell(axis.name, c.name, ((axis.name, v),), j) for j in range(spec.seeds)]
    for cross in spec.crosses:
        for v1 in cross.values[0]:
            for v2 in cross.values[1]:
                for c in spec.controllers:
                    cells += [Cell(cross.name, c.name, ((cross.axes[0], v1), (cross.axes[1], v2)), j)
                              for j in range(spec.seeds)]
    return cells


def bisection_cells(spec: StudySpec, rows: list[dict], round_: int) -> list[Cell]:
    """The next round: for each (controller, axis) and each verdict whose bracket is wider than
    asked, every seed at the value between its ends (``rows`` carry their verdicts: :func:`_joined`).
    Two verdicts that ask for the same value share its runs. Empty when every breaking point is located."""
    cells = []
    for axis in spec.axes:
        for c in [c for c in spec.controllers if axis.runs(c.name)]:
            mine = [r for r in rows if r["part"] == axis.name and r["controller"] == c.name]
            tested = {float(r["x"]) for r in mine}
            wanted: list[float] = []
            for verdict in VERDICTS:
                br = bp.bracket(bp.levels(mine, verdict), spec.hold_fraction)
                if br.where != "within":
                    continue
                v = bp.next_value(br.lo.value, br.hi.value, spacing=axis.spacing, precision=spec.precision,
                                  quantum=axis.quantum, integer=axis.knob == "formation_size")
                if v is not None and v not in tested and v not in wanted:
                    wanted.append(v)
            for v in sorted(wanted):
                cells += [Cell(axis.name, c.name, ((axis.name, axis.snap(v)),), j, round_) for j in range(spec.seeds)]
    return cells


def _cell_row(cell: Cell, key: str | None, message: str = "") -> dict:
    (a, x), *rest = cell.values
    a2, y = rest[0] if rest else (None, None)
    return {"part": cell.part, "controller": cell.controller, "axis": a, "x": x, "axis2": a2, "y": y,
            "seed": cell.seed, "round": cell.round, "key": key, "status": "rejected" if key is None else None,
            "message": message, **dict.fromkeys(VERDICTS)}


def study(
    source: str | Path | dict | StudySpec | None,
    out_dir: str | Path,
    *,
    quick: bool = False,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: Callable[[int, int, int], None] | None = None,
    report: bool = True,
    force: bool = False,
) -> StudyResult:
    """Run (or resume) a robustness study into ``out_dir`` and write its table and report.

    Args:
        source: a study TOML, a table, a StudySpec, or None for ``experiments/robustness.toml``.
        quick: the quick form (:meth:`StudySpec.quick`: 3 seeds, 4 values per axis, 10 s runs).
        backend, workers, address: as for sweeps (a local process pool by default, or Ray).
        progress: called after each finished run with (runs done this round, runs of the round, round).
        force: start afresh in a directory holding another study (without it: refused).

    Raises:
        ConfigError: a bad study file, before anything runs.
        KeyboardInterrupt: (Ctrl-C or SIGTERM) after the finished runs are journalled and the table written;
            the report is left to the run that resumes.
        OSError: (ENOSPC) a worker could not write because the disk is full: the study stops at once, that
            run is not journalled (a re-run redoes it) and every finished run is kept.
    """
    from quavmj.processes.backends import make_backend

    spec = source if isinstance(source, StudySpec) else load_study(default_study_file() if source is None else source)
    if quick:
        spec = spec.quick()
    if workers is not None and workers < 1:
        raise ConfigError("--workers", f"must be >= 1, got {workers}")
    header = "# quavmj robustness study, resolved (quavmj study robustness; docs/studies/robustness.md).\n"
    header += tomli_w.dumps(spec.to_table())
    out = claim_definition_dir(Path(out_dir), STUDY_DIR, header, force)  # locked until release_dir below

    journal = Journal(out / "rows.jsonl")
    import pyarrow.parquet  # noqa: F401  - now, so that a stop (Ctrl-C, SIGTERM) does not wait for the import
    rows: list[dict] = []
    tables: dict[str, dict] = {}
    engine = None
    n_workers = max(1, workers or os.cpu_count() or 1)
    start = time.perf_counter()
    executed, rounds, interrupted = 0, 0, False
    stopped: str | None = None  # a full disk, as the worker said it: the machine's failure, not the run's

    def add(cells: list[Cell]) -> list[dict]:
        new = []
        for cell in cells:
            try:
                sc = cell_scenario(spec, cell)
            except ConfigError as err:
                new.append(_cell_row(cell, None, str(err)))
                continue
            key = scenario_hash(sc)
            if key not in journal.rows and key not in tables:
                tables[key] = scenario_table(sc)
            new.append(_cell_row(cell, key))
        rows.extend(new)
        return new

    def execute(new: list[dict], round_: int) -> bool:
        """Run the new cells' distinct scenarios; False when a worker could not write (the study stops)."""
        nonlocal engine, executed, stopped
        todo = _compile_spread([r for r in new if r["key"] is not None and r["key"] not in journal.rows])
        if not todo:
            return True
        if engine is None:
            engine = make_backend(backend, workers, address)
        done = 0
        for result in engine.run([(tables[k], k, None, row_metrics) for k in todo]):
            if result.get("environment"):  # not the run's result: not journalled, redone on resume
                stopped = result["environment"]
                return False
            journal.append({"key": result["key"], "status": result["status"], "message": result["message"],
                            "worker_wall_s": result.get("worker_wall_s"), **(result.get("metrics") or {})})
            executed += 1
            done += 1
            if progress is not None:
                progress(done, len(todo), round_)
        return True

    completed = False
    try:
        with _sigterm_as_interrupt():  # SIGTERM stops the study as Ctrl-C does
            going = execute(add(grid_cells(spec)), 0)
            while going and rounds < spec.max_rounds:
                cells = bisection_cells(spec, _joined(rows, journal, spec.tracking_tol), rounds + 1)
                if not cells:
                    break
                rounds += 1
                going = execute(add(cells), rounds)
        completed = stopped is None
    except KeyboardInterrupt:
        interrupted = True
    finally:  # the finished runs are journalled: write what is done however the loop ended
        if engine is not None:
            engine.close(cancel=not completed)  # Ctrl-C or an error: end the workers, even mid-compile
        journal.close()
        wall = time.perf_counter() - start
        table = _joined(rows, journal, spec.tracking_tol)
        try:
            _write_table(out, table)
            log_session(out, wall, executed, n_workers, backend, interrupted)
        except OSError:
            if stopped is None:
                raise  # a full disk is reported below, with what to do
    if stopped is not None:
        release_dir(out)
        raise OSError(errno.ENOSPC, f"{stopped}: free some space and re-run the same command to resume "
                                    f"({len(journal.rows)} runs of the study are done and kept)")
    counts: dict[str, int] = {}
    for r in table:
        counts[str(r["status"])] = counts.get(str(r["status"]), 0) + 1
    result = StudyResult(out, spec, table, len({r["key"] for r in table if r["key"]}), executed, rounds, wall,
                         n_workers, interrupted, counts)
    if report and not interrupted:  # stopped: out quickly (the report's figures take seconds); a re-run writes it
        from quavmj.studies.robustness.report import write_report

        write_report(result)
    release_dir(out)
    if interrupted:
        raise KeyboardInterrupt
    return result


def _compile_spread(rows: list[dict]) -> list[str]:
    """The distinct keys to run, the first cell of each (part, controller) first.

    Why: each axis and controller is a pipeline variant of its own, compiled on its first run (up
    to a minute with a cold cache). The pool hands tasks out in order, so in plan order both
    workers would compile the same variant at once; with one cell of each group first, they
    compile different ones, and the rest of each group then loads them from the cache.
    """
    first: dict[tuple, str] = {}
    for r in rows:
        first.setdefault((r["part"], r["controller"]), r["key"])
    return list(dict.fromkeys([*first.values(), *(r["key"] for r in rows)]))


def _joined(rows: list[dict], journal: Journal, tracking_tol: float) -> list[dict]:
    """Each cell with its run's result and verdicts (status None: not run yet, no verdict)."""
    out = []
    for r in rows:
        res = journal.rows.get(r["key"]) if r["key"] is not None else None
        if res is None:
            out.append(dict(r))
            continue
        merged = {**r, **{k: v for k, v in res.items() if k != "key"}}
        merged.update(verdicts(merged, tracking_tol))
        out.append(merged)
    return out


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM raises KeyboardInterrupt in the main thread while the study runs (so that a
    ``kill`` or a scheduler's stop keeps the finished rows as Ctrl-C does); restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt("SIGTERM")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _write_table(out: Path, table: list[dict]) -> None:
    extra = sorted({k for r in table for k in r} - set(CELL_COLUMNS) - set(COLUMNS) - {"worker_wall_s"})
    write_parquet(out / "results.parquet", table, [*CELL_COLUMNS, *COLUMNS, *extra, "worker_wall_s"])


# --------------------------------------------------------------------------------------------
# CLI


