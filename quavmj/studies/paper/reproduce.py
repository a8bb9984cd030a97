"""``quavmj reproduce``: the paper's section-4 evidence (Figs 3–19, Table 1) under MuJoCo physics.

One call runs the experiment set of :mod:`quavmj.studies.paper.experiments` on a process pool (one
``quavmj.run`` per run directory ``DIR/runs/<name>``), then reads the run directories back to
draw the figures, write Table 1 and write ``report.md``, whose every measured number is computed
from those files (:mod:`quavmj.studies.paper.claims`). ``errata=True`` adds the literal readings that controllers/README.md §13
corrects and ``errata.md``. A run that diverges or violates a constraint is a result, reported
as such, never an error of the command.
"""

from __future__ import annotations

import csv
import io
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import quavmj
from quavmj.config.schema import ConfigError
from quavmj.outputs.labels import agent_label
from quavmj.outputs.rundir.files import prepare_out_dir, write_atomic
from quavmj.outputs.rundir.lock import check_run_dir, locked_dir
from quavmj.studies.paper.experiments import ERRATA, MAIN, Experiment

__all__ = ["ReproduceResult", "reproduce", "write_outputs"]


@dataclass(frozen=True)
class ReproduceResult:
    """What ``reproduce`` wrote: the run summaries by name, the files, and the measured claims."""

    out_dir: Path
    summaries: dict[str, dict]
    files: tuple[Path, ...]
    claims: tuple[Any, ...] = ()
    errata: tuple[Any, ...] = ()
    table1: tuple[dict, ...] = ()
    wall_s: float = 0.0
    run_wall_s: dict[str, float] = field(default_factory=dict)


def _run_one(name: str, overrides: dict[str, Any], out_dir: str, force: bool, literal: bool) -> tuple[str, dict]:
    """Worker (module level, so the spawn context can pickle it): one run, its summary back.

    A literal reading that the runner refuses to start (its checks at t = 0, e.g. a negative
    barrier width) is recorded as ``status = "rejected"`` with the runner's message.
    """
    import json
    import warnings

    from quavmj.config.scenario import dump_scenario, load_scenario

    try:
        with warnings.catch_warnings():
            if literal:  # a literal reading is wrong on purpose (e.g. the GraphCycleWarning): no noise
                warnings.simplefilter("ignore")
            result = quavmj.run("paper", overrides=overrides, out_dir=out_dir, force=force)
    except ConfigError as err:
        if not literal:
            raise
        sc = load_scenario("paper", overrides)
        summary = {"status": "rejected", "message": f"rejected before running: {err}", "scenario": sc.name,
                   "n_agents": sc.n, "steps": 0, "sim_s": 0.0, "wall_s": 0.0, "constraints_held": None,
                   "agents": []}
        out = prepare_out_dir(out_dir, force)
        write_atomic(out / "scenario.toml", dump_scenario(sc))
        write_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
        return name, summary
    return name, result.summary


def _experiments(errata: bool, duration: float | None) -> list[Experiment]:
    """The runs to make, each with its logging rate (and ``duration``) folded into the overrides."""
    out = []
    for e in list(MAIN) + (list(ERRATA) if errata else []):
        extra: dict[str, Any] = {"output.log_every": e.log_every}
        if duration is not None:
            extra["duration"] = float(duration)
        out.append(Experiment(e.name, {**e.overrides, **extra}, e.title, e.literal, e.log_every))
    return out


def _validate(experiments: Sequence[Experiment]) -> None:
    """Every scenario is checked before any run starts (a bad --duration fails at once)."""
    from quavmj.config.scenario import load_scenario

    for e in experiments:
        load_scenario("paper", e.overrides)


def run_set(experiments: Sequence[Experiment], runs_dir: Path, *, workers: int, force: bool,
            progress: Callable[[int], None] | None = None) -> dict[str, dict]:
    """Run ``experiments`` into ``runs_dir/<name>`` on ``workers`` spawned processes."""
    summaries: dict[str, dict] = {}
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = [pool.submit(_run_one, e.name, e.overrides, str(runs_dir / e.name), force, e.literal) for e in experiments]
        for fut in as_completed(futures):
            name, summary = fut.result()
            summaries[name] = summary
            if progress is not None:
                progress(1)
    return {e.name: summaries[e.name] for e in experiments}


# --------------------------------------------------------------------------------------------
# Writing the tables and reports


def _table1_md(rows: list[dict]) -> str:
    lines = [
        "# Table 1 — transmissions under the three trigger mechanisms",
        "",
        "Counting (controllers/README.md §9): one transmission is one update of one agent's held 3-vector; the two loops",
        "are counted separately. The paper's Table 1 is agent 1 (QUAV 2)'s torque (attitude) loop over 40 s.",
        "",
        "## agent 1 (QUAV 2), attitude (torque) loop, beside the paper",
        "",
        "| method | n (measured) | h [s] | r (measured) | n (paper) | r (paper) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        if r["agent"] == 1 and r["loop"] == "attitude":
            lines.append(f"| {r['method']} | {r['n']:,} | {r['h']:g} | {100 * r['r']:.1f} % | "
                         f"{r['paper_n']:,} | {100 * r['paper_r']:.0f} % |")
    steps = rows[0]["steps"] if rows else 0
    lines += ["", f"Run length: {steps:,} steps.", "", "## Every agent and both loops", "",
              "| method | agent (QUAV) | loop | n | h [s] | r |", "|---|---:|---|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['method']} | {r['agent']} ({r['quav']}) | {r['loop']} | {r['n']:,} | {r['h']:g} | {100 * r['r']:.1f} % |")
    return "\n".join(lines) + "\n"


def _table1_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    cols = ["method", "agent", "quav", "loop", "n", "h", "r", "steps", "paper_n", "paper_r"]
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r[k] is None else r[k]) for k in cols})
    return buf.getvalue()


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _errata_rows(outcomes) -> list[str]:
    lines = ["| literal reading | run | outcome |", "|---|---|---|"]
    for o in outcomes:
        lines.append(f"| {_cell(o.reading)} | `{o.name}` | {_cell(o.outcome)} |")
    return lines


def _errata_md(outcomes, summaries: Mapping[str, dict]) -> str:
    lines = [
        "# Errata: what each literal reading of the paper does",
        "",
        "Each run is the paper scenario (controllers/README.md §3, §12) with exactly one corrected reading of controllers/README.md §13",
        "put back as printed. Numbers are computed from `runs/<name>/` (summary.json, timeseries.npz);",
        "'late' means the last 10 s of the run. Agent indices in the runner's messages are 0-based;",
        "QUAV numbers are 1-based.",
        "",
        *_errata_rows(outcomes),
        "",
        "## Details",
        "",
    ]
    for o in outcomes:
        s = summaries.get(o.name, {})
        lines += [f"### `{o.name}` — {o.reading}", "",
                  f"* status: {o.status}" + (f" — {o.message}" if o.message else ""),
                  f"* simulated: {s.get('sim_s', float('nan')):.3f} s"]
        if o.first_violation:
            from quavmj.outputs.rundir.data import GROUP_LABEL

            tv, ag, g = o.first_violation
            lines.append(f"* first constraint crossed: {GROUP_LABEL[g]} of {agent_label(ag)} at t = {tv:.3f} s")
        if o.est_blowup_at is not None:
            lines.append(f"* disturbance-estimate error first exceeds 10 at t = {o.est_blowup_at:.3f} s")
        if o.late_ptp is not None:
            lines.append(f"* late tracking error: max {1e3 * o.late_max_err:.2f} mm, peak-to-peak "
                         f"{1e3 * o.late_ptp:.2f} mm; late max tilt {o.late_max_tilt_deg:.1f}°")
        lines.append("")
    return "\n".join(lines)


def _report_md(claims, rows, outcomes, summaries: Mapping[str, dict], titles: Mapping[str, str]) -> str:
    held = sum(c.holds is True for c in claims)
    lines = [
        "# quavmj reproduction of the paper's section 4 under MuJoCo physics",
        "",
        "Every measured value below is computed from the run directories under `runs/` (their",
        "`summary.json` and `timeseries.npz`) by `quavmj.studies.paper.claims`; the paper's values are its own text and",
        "Table 1. Controller: controllers/README.md §5–§11 with the §12 parameters (the paper's typos corrected, §13).",
        "",
        f"**{held} of {len(claims)} claims hold.**",
        "",
        "## Claims",
        "",
        "| claim | measured | paper | verdict |",
        "|---|---|---|---|",
    ]
    for c in claims:
        lines.append(f"| {_cell(c.claim)} | {_cell(c.measured)} | {_cell(c.paper)} | **{c.verdict}** |")
    lines += ["", "Notes:", ""]
    lines += [f"* {c.key}: {c.note}" for c in claims if c.note]
    lines += ["", "## Table 1 (agent 1 = QUAV 2, attitude/torque loop)", "",
              "| method | n | h [s] | r | paper n | paper r |", "|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r["agent"] == 1 and r["loop"] == "attitude":
            lines.append(f"| {r['method']} | {r['n']:,} | {r['h']:g} | {100 * r['r']:.1f} % | "
                         f"{r['paper_n']:,} | {100 * r['paper_r']:.0f} % |")
    lines += ["", "Every agent and both loops: `table1.md`, `table1.csv`.", ""]
    if outcomes:
        lines += ["## Errata (literal readings, controllers/README.md §13)", "", *_errata_rows(outcomes), "",
                  "Details: `errata.md`.", ""]
    lines += ["## Runs", "", "| run | what | status | simulated [s] | wall [s] |", "|---|---|---|---:|---:|"]
    for name, s in summaries.items():
        lines.append(f"| `{name}` | {_cell(titles.get(name, ''))} | {s['status']}"
                     f"{' — ' + _cell(s['message']) if s['message'] else ''} | {s['sim_s']:.3f} | {s['wall_s']:.2f} |")
    return "\n".join(lines) + "\n"


def write_outputs(out_dir: str | Path, *, errata: bool | None = None, figures: bool = True) -> ReproduceResult:
    """Figures, Table 1, report.md (and errata.md) from the run directories in ``out_dir/runs``.

    Separate from running so that the report can be regenerated from (or checked against) the
    files alone. ``errata=None`` includes the errata section when its runs exist.
    """
    from quavmj.outputs.rundir.data import RunData
    from quavmj.studies.paper import claims as cl
    from quavmj.studies.paper.figures import write_all

    out = Path(out_dir)
    runs_dir = out / "runs"
    names = [e.name for e in MAIN]
    err_names = [e.name for e in ERRATA]
    if errata is None:
        errata = all((runs_dir / n / "summary.json").exists() for n in err_names)
    missing = [n for n in names + (err_names if errata else []) if not (runs_dir / n / "summary.json").exists()]
    if missing:
        raise ConfigError("", f"{runs_dir}: missing run directories {', '.join(missing)} (run `quavmj reproduce` first)")
    runs = {n: RunData(runs_dir / n) for n in names + (err_names if errata else [])}
    files: list[Path] = []
    try:
        if figures:
            files += write_all(runs, out / "figures")
        rows = cl.table1_rows(runs)
        write_atomic(out / "table1.md", _table1_md(rows))
        write_atomic(out / "table1.csv", _table1_csv(rows))
        files += [out / "table1.md", out / "table1.csv"]
        claims = cl.paper_claims(runs)
        outcomes = []
        if errata:
            readings = {e.name: e.title for e in ERRATA}
            outcomes = [cl.errata_outcome(runs[n], readings[n], runs["nominal_aetm"]) for n in err_names]
        summaries = {n: r.summary for n, r in runs.items()}
        titles = {e.name: e.title for e in (*MAIN, *ERRATA)}
        if errata:
            write_atomic(out / "errata.md", _errata_md(outcomes, summaries))
            files.append(out / "errata.md")
        write_atomic(out / "report.md", _report_md(claims, rows, outcomes, summaries, titles))
        files.append(out / "report.md")
    finally:
        for r in runs.values():
            r.close()
    return ReproduceResult(out, summaries, tuple(files), tuple(claims), tuple(outcomes), tuple(rows))


def reproduce(
    out_dir: str | Path,
    *,
    errata: bool = False,
    duration: float | None = None,
    workers: int = 2,
    progress: Callable[[int], None] | None = None,
    force: bool = False,
) -> ReproduceResult:
    """Run the paper's experiment set (and the errata set) into ``out_dir`` and write the evidence.

    Args:
        out_dir: receives ``runs/<name>/``, ``figures/fig*.png``, ``table1.md``, ``table1.csv``,
            ``report.md`` (and ``errata.md``). An existing non-empty directory needs ``force``.
        errata: also run the literal readings of controllers/README.md §13.
        duration: simulated seconds of every run (default: the paper's 40 s).
        workers: processes (spawned) running the simulations.
        progress: called with 1 after each finished run.

    Raises:
        ValueError / ConfigError: bad arguments, before anything runs.
    """
    if not isinstance(workers, int) or workers < 1:
        raise ConfigError("workers", f"must be an integer >= 1, got {workers!r}")
    if duration is not None and not duration > 0:
        raise ConfigError("duration", f"must be > 0 s, got {duration}")
    experiments = _experiments(errata, duration)
    _validate(experiments)
    check_run_dir(out_dir, force)  # one held by another command: refused, naming its pid
    with locked_dir(prepare_out_dir(out_dir, force)) as out:
        start = time.perf_counter()
        summaries = run_set(experiments, out / "runs", workers=workers, force=force, progress=progress)
        result = write_outputs(out, errata=errata)
        wall = time.perf_counter() - start
    return ReproduceResult(result.out_dir, summaries, result.files, result.claims, result.errata, result.table1,
                           wall, {n: s["wall_s"] for n, s in summaries.items()})


# --------------------------------------------------------------------------------------------
# CLI


