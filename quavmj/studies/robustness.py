"""The robustness atlas: ``quavmj study robustness --out DIR`` (``experiments/robustness.toml``).

For every controller, one axis at a time from the base scenario and on crossed grids, every
cell over the same seeds; then each breaking point bisected (:mod:`quavmj.studies.breaking_point`)
in rounds, every (controller, axis) pair's next value of a round running in parallel. A run is
keyed by the hash of its resolved scenario and journalled in ``DIR/rows.jsonl`` (fsynced) when it
finishes, so re-running the same command resumes: the rounds are a function of the rows, so they
replay to the same values and only the missing runs execute. A cell the scenario rejects is a
``rejected`` row (listed in the report); the rest of the study goes on.

Outputs in DIR: ``study.toml`` (the study as resolved), ``rows.jsonl`` (one result per run),
``results.parquet`` (one row per cell: part, controller, axis values, seed, round, status and the
run's metrics, :mod:`quavmj.studies.robustness_metrics`), ``sessions.jsonl`` (each invocation's
wall time, runs and workers), ``robustness.md`` and ``fig_*.png`` (:mod:`quavmj.studies.robustness_report`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import tomli_w

from quavmj.config.scenario import scenario_hash, scenario_table
from quavmj.config.schema import ConfigError
from quavmj.outputs.files import OutputDirError, write_atomic
from quavmj.studies import breaking_point as bp
from quavmj.studies.robustness_cells import Cell, cell_scenario
from quavmj.studies.robustness_metrics import COLUMNS
from quavmj.studies.robustness_spec import StudySpec, load_study
from quavmj.studies.sweep_results import Journal, write_parquet

__all__ = ["study", "StudyResult", "grid_cells", "bisection_cells", "add_cli", "default_study_file"]

CELL_COLUMNS = ("part", "controller", "axis", "x", "axis2", "y", "seed", "round", "key", "status", "message")


def default_study_file() -> Path:
    """The shipped ``experiments/robustness.toml``."""
    from importlib.resources import files

    return Path(str(files("quavmj.experiments") / "robustness.toml"))


@dataclass
class StudyResult:
    """What a study call did: the table (one row per cell), the run counts and the rounds."""

    out_dir: Path
    spec: StudySpec
    rows: list[dict]
    runs: int  # distinct scenarios of the study
    executed: int  # run by this call
    rounds: int  # bisection rounds done
    wall_s: float
    workers: int
    interrupted: bool = False
    counts: dict[str, int] = field(default_factory=dict)


def grid_cells(spec: StudySpec) -> list[Cell]:
    """Round 0: every axis value and every crossed pair, for every controller and seed."""
    cells = []
    for axis in spec.axes:
        for v in axis.values:
            for c in spec.controllers:
                cells += [Cell(axis.name, c.name, ((axis.name, v),), j) for j in range(spec.seeds)]
    for cross in spec.crosses:
        for v1 in cross.values[0]:
            for v2 in cross.values[1]:
                for c in spec.controllers:
                    cells += [Cell(cross.name, c.name, ((cross.axes[0], v1), (cross.axes[1], v2)), j)
                              for j in range(spec.seeds)]  # fmt: skip
    return cells


def bisection_cells(spec: StudySpec, rows: list[dict], round_: int) -> list[Cell]:
    """The next round: for each (controller, axis) whose bracket is wider than asked, every seed
    at the value between its ends. Empty when every breaking point is located."""
    cells = []
    for axis in spec.axes:
        for c in spec.controllers:
            mine = [r for r in rows if r["part"] == axis.name and r["controller"] == c.name]
            br = bp.bracket(bp.levels(mine), spec.hold_fraction)
            if br.where != "within":
                continue
            v = bp.next_value(br.lo.value, br.hi.value, spacing=axis.spacing, precision=spec.precision,
                              quantum=axis.quantum, integer=axis.knob == "formation_size")  # fmt: skip
            if v is None or any(float(r["x"]) == v for r in mine):
                continue
            cells += [Cell(axis.name, c.name, ((axis.name, axis.snap(v)),), j, round_) for j in range(spec.seeds)]
    return cells


def _cell_row(cell: Cell, key: str | None, message: str = "") -> dict:
    (a, x), *rest = cell.values
    a2, y = rest[0] if rest else (None, None)
    return {"part": cell.part, "controller": cell.controller, "axis": a, "x": x, "axis2": a2, "y": y,
            "seed": cell.seed, "round": cell.round, "key": key, "status": "rejected" if key is None else None,
            "message": message}  # fmt: skip


def _prepare_dir(out_dir: Path, header: str) -> Path:
    out_dir = Path(out_dir)
    marker = out_dir / "study.toml"
    if out_dir.exists():
        if not out_dir.is_dir():
            raise OutputDirError(f"--out {out_dir}: exists and is not a directory")
        if any(out_dir.iterdir()) and not marker.exists():
            raise OutputDirError(f"--out {out_dir}: not empty and not a study directory (no study.toml)")
        if marker.exists() and marker.read_text() != header:
            raise OutputDirError(f"--out {out_dir}: holds a different study (its study.toml differs); "
                                 "resume with the same file and options, or use another directory")  # fmt: skip
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputDirError(f"--out {out_dir}: cannot create ({err.strerror or err})") from None
    return out_dir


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
) -> StudyResult:
    """Run (or resume) a robustness study into ``out_dir`` and write its table and report.

    Args:
        source: a study TOML, a table, a StudySpec, or None for ``experiments/robustness.toml``.
        quick: the quick form (:meth:`StudySpec.quick`: 3 seeds, 4 values per axis, 10 s runs).
        backend, workers, address: as for sweeps (a local process pool by default, or Ray).
        progress: called after each finished run with (runs done this round, runs of the round, round).

    Raises:
        ConfigError: a bad study file, before anything runs.
        KeyboardInterrupt: after the finished runs are journalled and the table written.
    """
    from quavmj.studies.sweep_backends import make_backend

    spec = source if isinstance(source, StudySpec) else load_study(default_study_file() if source is None else source)
    if quick:
        spec = spec.quick()
    if workers is not None and workers < 1:
        raise ConfigError("--workers", f"must be >= 1, got {workers}")
    header = "# quavmj robustness study, resolved (quavmj study robustness; docs/studies/robustness.md).\n"
    header += tomli_w.dumps(spec.to_table())
    out = _prepare_dir(Path(out_dir), header)
    write_atomic(out / "study.toml", header)

    journal = Journal(out / "rows.jsonl")
    rows: list[dict] = []
    tables: dict[str, dict] = {}
    engine = None
    n_workers = max(1, workers or os.cpu_count() or 1)
    start = time.perf_counter()
    executed, rounds, interrupted = 0, 0, False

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

    def execute(new: list[dict], round_: int) -> None:
        nonlocal engine, executed
        todo = _compile_spread([r for r in new if r["key"] is not None and r["key"] not in journal.rows])
        if not todo:
            return
        if engine is None:
            engine = make_backend(backend, workers, address)
        done = 0
        for result in engine.run([(tables[k], k, None, "robustness") for k in todo]):
            journal.append({"key": result["key"], "status": result["status"], "message": result["message"],
                            "worker_wall_s": result.get("worker_wall_s"), **(result.get("metrics") or {})})  # fmt: skip
            executed += 1
            done += 1
            if progress is not None:
                progress(done, len(todo), round_)

    completed = False
    try:
        execute(add(grid_cells(spec)), 0)
        while rounds < spec.max_rounds:
            cells = bisection_cells(spec, _joined(rows, journal), rounds + 1)
            if not cells:
                break
            rounds += 1
            execute(add(cells), rounds)
        completed = True
    except KeyboardInterrupt:
        interrupted = True
    finally:  # the finished runs are journalled: write what is done however the loop ended
        if engine is not None:
            engine.close(cancel=not completed)  # Ctrl-C or an error: drop what has not started
        journal.close()
        wall = time.perf_counter() - start
        table = _joined(rows, journal)
        _write_table(out, table)
        _log_session(out, wall, executed, n_workers, backend, interrupted)
    counts: dict[str, int] = {}
    for r in table:
        counts[str(r["status"])] = counts.get(str(r["status"]), 0) + 1
    result = StudyResult(out, spec, table, len({r["key"] for r in table if r["key"]}), executed, rounds, wall,
                         n_workers, interrupted, counts)  # fmt: skip
    if report:
        from quavmj.studies.robustness_report import write_report

        write_report(result)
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


def _joined(rows: list[dict], journal: Journal) -> list[dict]:
    """Each cell with its run's result (status None: not run yet)."""
    out = []
    for r in rows:
        res = journal.rows.get(r["key"]) if r["key"] is not None else None
        if res is None:
            out.append(dict(r))
            continue
        merged = {**r, **{k: v for k, v in res.items() if k != "key"}}
        out.append(merged)
    return out


def _write_table(out: Path, table: list[dict]) -> None:
    extra = sorted({k for r in table for k in r} - set(CELL_COLUMNS) - set(COLUMNS) - {"worker_wall_s"})
    write_parquet(out / "results.parquet", table, [*CELL_COLUMNS, *COLUMNS, *extra, "worker_wall_s"])


def _log_session(out: Path, wall: float, executed: int, workers: int, backend: str, interrupted: bool) -> None:
    line = {"finished": time.strftime("%Y-%m-%dT%H:%M:%S"), "wall_s": round(wall, 3), "runs_executed": executed,
            "workers": workers, "backend": backend, "interrupted": interrupted}  # fmt: skip
    path = out / "sessions.jsonl"
    previous = path.read_text() if path.exists() else ""
    write_atomic(path, previous + json.dumps(line) + "\n")


def sessions(out: Path) -> list[dict]:
    """Every invocation of the study in ``out`` (``sessions.jsonl``)."""
    path = Path(out) / "sessions.jsonl"
    if not path.exists():
        return []
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


# --------------------------------------------------------------------------------------------
# CLI


def cmd_study(args: argparse.Namespace) -> int:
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
                    address=args.address, progress=tick)  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    if not args.quiet:
        status = ", ".join(f"{k} {v}" for k, v in sorted(res.counts.items()))
        print(f"{res.spec.name}: {len(res.rows)} cells, {res.runs} runs ({res.executed} run now), "
              f"{res.rounds} bisection rounds, {res.wall_s:.0f} s on {res.workers} {args.backend} workers: {status}")  # fmt: skip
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
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    parser.set_defaults(func=cmd_study)
