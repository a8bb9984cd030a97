"""The robustness atlas's report: ``DIR/robustness.md`` and its figures, from the study's table only.

Every number here is computed from the rows of ``results.parquet`` (the :class:`StudyResult`'s
``rows``, each with its three verdicts from :mod:`quavmj.studies.robustness.verdicts`) and
``sessions.jsonl``: the three breaking points of every (controller, axis) with the failure mode at
each (:mod:`quavmj.studies.robustness.breaking_point`), hold fractions with two-sided Clopper-Pearson
intervals, medians and 10-90 % bands of the tracking error, the crossed grids per verdict, the
event triggers' inter-event times at the nominal point, and the transmissions AETM saves.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from quavmj.outputs.rundir.files import write_atomic
from quavmj.studies.robustness import breaking_point as bp
from quavmj.studies.robustness.figures import plot_axis, plot_cross
from quavmj.studies.robustness.outcome import sessions
from quavmj.studies.robustness.selection import axis_rows, fmt_value, rows_at, spread
from quavmj.studies.robustness.spec import KNOBS
from quavmj.studies.robustness.verdicts import GROUP_NAMES, LABELS, VALID, VERDICTS, failure_mode

if TYPE_CHECKING:
    from quavmj.studies.robustness.outcome import StudyResult
    from quavmj.studies.robustness.spec import Axis, StudySpec

__all__ = ["write_report", "breaking_points", "format_breaking_point", "breaking_point_table", 
           "describe_axes", "trigger_table", "nominal_rows", "failure_text"]


def breaking_points(spec: StudySpec, rows: Sequence[dict]) -> dict[tuple[str, str, str], bp.Bracket]:
    """(axis, controller, verdict) -> its bracket, from the rows of that axis (grid and bisection)."""
    return {(a.name, c.name, v): bp.bracket(bp.levels(axis_rows(rows, a.name, c.name), v), spec.hold_fraction)
            for a in spec.axes for c in spec.controllers for v in VERDICTS}


def _span(values: list[float], unit: str = "s") -> str:
    lo, hi = min(values), max(values)
    return f"{lo:.2f} {unit}" if math.isclose(lo, hi, abs_tol=5e-3) else f"{lo:.2f}-{hi:.2f} {unit}"


def failure_text(runs: Sequence[dict], verdict: str) -> str:
    """How the runs of one value that do not hold ``verdict`` broke: the constraint group crossed
    first (how many, when), the tracking error, or the divergence time."""
    bad = [r for r in runs if r.get(verdict) is False]
    if not bad:
        return ""
    modes = [failure_mode(r) for r in bad]
    diverged = [m["diverged_t"] for m in modes if m["diverged"] and m["diverged_t"] is not None]
    n_div = sum(m["diverged"] for m in modes)
    parts = []
    if verdict == "holds_constraints":
        first = Counter(m["crossed"][0] for m in modes if m["crossed"])
        for g, k in first.most_common():
            ts = [m["crossed"][1] for m in modes if m["crossed"] and m["crossed"][0] == g]
            parts.append(f"{GROUP_NAMES.get(g, g)} crossed first in {k}/{len(bad)} at t = {_span(ts)}")
    elif verdict == "holds_tracking":
        errs = [m["max_err"] for m in modes if not m["diverged"] and m["max_err"] is not None]
        if errs:
            parts.append(f"error after settling {1e3 * float(np.median(errs)):.0f} mm (median of {len(errs)})")
    if n_div:
        parts.append(f"diverged {n_div}/{len(bad)}" + (f" at t = {_span(diverged)}" if diverged else ""))
    return "; ".join(parts)


def format_breaking_point(axis: Axis, br: bp.Bracket, rows: Sequence[dict] = (), verdict: str = "") -> str:
    """One table cell: the breaking point with its bracket, how many seeds held there, and the
    failure mode at the first failing value (from ``rows``, the axis's rows of this controller)."""
    u = f" {axis.unit}" if axis.unit else ""
    if br.lo is None and br.hi is None:
        return "no valid runs"
    if br.where == "beyond":
        return f"beyond the range (≥ {fmt_value(br.lo.value)}{u}; {br.lo.held}/{br.lo.n} held there)"
    why = failure_text(rows_at(rows, br.hi.value), verdict) if verdict else ""
    why = f" — {why}" if why else ""
    if br.where == "below":
        return f"below the range (< {fmt_value(br.hi.value)}{u}; {br.hi.held}/{br.hi.n} held there{why})"
    flag = "; holds again above" if br.non_monotone else ""
    return (f"{fmt_value(br.lo.value)}{u} ({br.lo.held}/{br.lo.n} held; fails at {fmt_value(br.hi.value)}: "
            f"{br.hi.held}/{br.hi.n}{why}){flag}")


def breaking_point_table(spec: StudySpec, rows: Sequence[dict], verdict: str) -> list[str]:
    """The markdown table of one verdict's breaking points: an axis per row, a controller per column."""
    brackets = breaking_points(spec, rows)
    md = ["| axis | " + " | ".join(c.name for c in spec.controllers) + " |", "|---|" + "---|" * len(spec.controllers)]
    for a in spec.axes:
        cells = [format_breaking_point(a, brackets[(a.name, c.name, verdict)], axis_rows(rows, a.name, c.name), verdict)
                 if a.runs(c.name) else "(not run on this axis)" for c in spec.controllers]
        md.append(f"| {a.name} [{a.unit}] | " + " | ".join(cells) + " |")
    return md


def _rate(rows: Sequence[dict], **where) -> tuple[float | None, int, int]:
    """Mean transmission rate (per control call) and constraint-holding/valid counts of the matching rows."""
    sel = [r for r in rows if r["status"] in VALID and all(r.get(k) == v for k, v in where.items())]
    rates = [float(r["rate"]) for r in sel if r.get("rate") is not None]
    return (float(np.mean(rates)) if rates else None), sum(bool(r.get("holds_constraints")) for r in sel), len(sel)


def _saved_table(spec: StudySpec, rows: Sequence[dict]) -> list[str]:
    """AETM's transmissions against time-driven's at each level of the communication axes and cross."""
    names = {c.name for c in spec.controllers}
    if not {"AETM", "time"} <= names:
        return ["(the study has no AETM and time-driven controllers to compare)"]
    md = ["| where | value | AETM rate | time-driven rate | saved | AETM holds constraints | time-driven holds constraints |",
          "|---|---|---|---|---|---|---|"]
    comm = [a for a in spec.axes if any(k.startswith("network.") for k in a.keys) or a.knob == "burst_loss"]
    for axis in comm:
        for x in sorted({float(r["x"]) for r in rows if r["part"] == axis.name}):
            ra, ha, na = _rate(rows, part=axis.name, controller="AETM", x=x)
            rt, ht, nt = _rate(rows, part=axis.name, controller="time", x=x)
            if not (na and nt):  # a bisection value of one of them only
                continue
            md.append(_saved_row(axis.name, f"{fmt_value(x)} {axis.unit}", ra, rt, ha, na, ht, nt))
    for cross in spec.crosses:
        ua, ub = spec.axis(cross.axes[0]).unit, spec.axis(cross.axes[1]).unit
        if not any(spec.axis(n) in comm for n in cross.axes):
            continue
        for x in cross.values[0]:
            for y in cross.values[1]:
                ra, ha, na = _rate(rows, part=cross.name, controller="AETM", x=x, y=y)
                rt, ht, nt = _rate(rows, part=cross.name, controller="time", x=x, y=y)
                md.append(_saved_row(cross.name, f"{fmt_value(x)} {ua}, {fmt_value(y)} {ub}", ra, rt, ha, na, ht, nt))
    return md


def _saved_row(where: str, value: str, ra, rt, ha, na, ht, nt) -> str:
    saved = f"{1 - ra / rt:.0%}" if ra is not None and rt else "-"
    fa = f"{ra:.3f}" if ra is not None else "-"
    ft = f"{rt:.3f}" if rt is not None else "-"
    return f"| {where} | {value} | {fa} | {ft} | {saved} | {ha}/{na} | {ht}/{nt} |"


def describe_axes(spec: StudySpec) -> list[str]:
    """What each axis changes, from the study file: its keys (or knob), its values and its ``set``."""
    md = ["| axis | values | what changes (from the study file) |", "|---|---|---|"]
    for a in spec.axes:
        what = KNOBS[a.knob] if a.knob else ", ".join(f"`{k}`" for k in a.keys) + (
            f" = value × {a.to_si:g}" if a.to_si != 1 else " = value")
        if a.set:
            what += "; with " + ", ".join(f"`{k} = {_val(v)}`" for k, v in a.set.items())
        if a.controllers:
            what += f" (only {', '.join(a.controllers)})"
        vals = ", ".join(fmt_value(v) for v in a.values)
        md.append(f"| {a.name} | {vals} {a.unit}{' (log)' if a.spacing == 'log' else ''} | {what} |")
    return md


def _val(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return f'"{v}"' if isinstance(v, str) else str(v)


def nominal_rows(spec: StudySpec, rows: Sequence[dict]) -> tuple[str, list[dict]]:
    """The runs at the nominal point (the base scenario with the paper's disturbances at ×1: the
    ``disturbance_scale`` axis at 1), with a label saying where they come from."""
    axis = next((a for a in spec.axes if a.knob == "disturbance_scale" and 1.0 in a.values), None)
    if axis is None:
        return "", []
    return f"{axis.name} = 1", [r for r in rows if r["part"] == axis.name and float(r["x"]) == 1.0 and r["status"] in VALID]


def _loops(rows: Sequence[dict]) -> list[str]:
    return sorted({k[len("iet_median_"):] for r in rows for k, v in r.items() if k.startswith("iet_median_") and v is not None})


def _med(values) -> float | None:
    vals = [float(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return float(np.median(vals)) if vals else None


def _min(values) -> float | None:
    vals = [float(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return min(vals) if vals else None


def trigger_table(spec: StudySpec, rows: Sequence[dict]) -> list[str]:
    """Per controller and loop at the nominal point: the inter-event times (median of the runs'
    medians, lowest 5th percentile and minimum over the runs), the fraction of events one control
    period after the previous (the shortest a trigger can give) and whether that makes it Zeno-like."""
    label, nominal = nominal_rows(spec, rows)
    if not nominal:
        return ["(no nominal runs: the study has no disturbance-scale axis at ×1)"]
    md = [f"At the nominal point ({label}: the base scenario, the paper's disturbances), over {spec.seeds} seeds. "
          "The fraction at one period counts inter-event times equal to one control period, the shortest a trigger "
          "can give: a loop whose events mostly come on consecutive calls fires at the step resolution (Zeno-like "
          "there); a time-driven loop does so by design.", "",
          "| controller | loop | transmissions per call | IET median [ms] | IET 5th pct [ms] | IET min [ms] | at one period | Zeno-like |",
          "|---|---|---|---|---|---|---|---|"]
    for c in spec.controllers:
        mine = [r for r in nominal if r["controller"] == c.name]
        for loop in _loops(mine):
            med = _med(r.get(f"iet_median_{loop}") for r in mine)
            p5 = _min(r.get(f"iet_p5_{loop}") for r in mine)
            mn = _min(r.get(f"iet_min_{loop}") for r in mine)
            at = _med(r.get(f"iet_at_period_{loop}") for r in mine)
            rate = _med(r.get(f"rate_{loop}") for r in mine)
            every = rate is not None and rate > 1 - 1e-9
            zeno = "time-driven (every call)" if every else ("yes" if at is not None and at >= 0.5 else
                                                            ("partly" if at is not None and at > 0 else "no"))
            md.append(f"| {c.name} | {loop} | {_f3(rate)} | {_ms(med)} | {_ms(p5)} | {_ms(mn)} | "
                      f"{'-' if at is None else f'{at:.0%}'} | {zeno} |")
    return md


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{1e3 * v:.3g}"


def _f3(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def _designed(spec: StudySpec) -> str:
    yes = [c.name for c in spec.controllers if c.designed_for_bounds]
    no = [c.name for c in spec.controllers if not c.designed_for_bounds]
    text = ("Every controller is judged against the same constraints, the base scenario's (the paper's bounds on "
            "position, velocity, attitude and body rate).")
    if yes:
        text += f" Designed for them (barrier-Lyapunov backstepping): {', '.join(yes)}."
    if no:
        text += f" Not designed for them (they neither know nor enforce the bounds): {', '.join(no)}."
    return text


def _value_cell(sel: list[dict]) -> str:
    if not sel:
        return "-"
    parts = []
    for v in VERDICTS:
        held = sum(bool(r.get(v)) for r in sel)
        lo, hi = bp.interval(held, len(sel))
        parts.append(f"{LABELS[v][0].upper()} {held}/{len(sel)} [{lo:.2f}, {hi:.2f}]")
    errs = [float(r["max_err"]) * 1e3 for r in sel if r.get("max_err") is not None and r["status"] != "diverged"]
    p10, p50, p90 = spread(errs)
    err = f"{p50:.1f} [{p10:.1f}-{p90:.1f}] mm" if errs else "-"
    return "; ".join(parts) + f"; err {err}"


def write_report(result: StudyResult) -> Path:
    """Write ``robustness.md`` and its figures into the study's directory; its path."""

    spec, rows, out = result.spec, result.rows, result.out_dir
    runs = {r["key"]: r for r in rows if r["key"] is not None and r["status"] is not None}
    valid = [r for r in runs.values() if r["status"] in VALID]
    compute = sum(float(r.get("worker_wall_s") or 0.0) for r in runs.values())
    sess = sessions(out)
    wall = sum(s["wall_s"] for s in sess)
    n_grid = sum(r["round"] == 0 for r in rows)
    rejected = [r for r in rows if r["status"] == "rejected"]
    failed = [r for r in runs.values() if r["status"] == "failed"]
    pending = [r for r in rows if r["status"] is None]
    workers = sorted({s["workers"] for s in sess})
    backends = sorted({s["backend"] for s in sess})
    md = [f"# Robustness atlas: {spec.name}", ""]
    if result.interrupted or pending:
        md += [f"**Incomplete: {len(pending)} cells not run yet** (interrupted; re-run the same command to resume).", ""]
    md += [
        f"- **{len(runs)} runs** ({len(valid)} valid, {len(failed)} failed to run) for {len(rows)} cells: {n_grid} grid and "
        f"crossed cells, {len(rows) - n_grid} in {result.rounds} bisection rounds; {len(rejected)} cells rejected by the scenario.",
        f"- Seeds 0-{spec.seeds - 1} in every cell, shared by every controller (paired): seed *j* draws the disturbance "
        f"phases from `default_rng([{spec.sample_seed}, j])` and is the scenario seed (links, gusts, noise). "
        f"{spec.duration:g} s runs, tracking error after {spec.settle_s:g} s; base scenario `{spec.base_label}`.",
        f"- Compute: {compute:.0f} s of runs; wall time {wall:.0f} s over {len(sess)} invocation(s) on "
        f"{', '.join(map(str, workers))} worker(s) ({', '.join(backends)}).",
        "- Three verdicts per run, from its own metrics (`quavmj/studies/robustness/verdicts.py`): it **holds its "
        "constraints** when no agent crossed any bound at any step and it did not diverge; it **holds its tracking** "
        f"when it did not diverge and its largest tracking error after settling is ≤ {spec.tracking_tol:g} m "
        "(`tracking_tol`); it **holds its stability** when it did not diverge. A run that failed to run has no verdict. "
        "The runs are not stopped at a crossing (`safety.strict` is off), so every run has all three.",
        f"- A value holds a verdict when ≥ {spec.hold_fraction:.0%} of its seeds hold it. Each verdict's breaking point "
        f"is the largest tested value up to which every tested value holds; each is bisected on its own, to within "
        f"{spec.precision:.0%} (or one quantum), in at most {spec.max_rounds} rounds (a round tests the next value of "
        "every verdict whose bracket is open, every seed; the three verdicts of a run come from the one run).",
        f"- {_designed(spec)}",
        "",
        "## The axes",
        "",
        *describe_axes(spec),
        "",
        "## Breaking points",
        "",
        "At each breaking point: the last value that holds, the first that fails and its failure mode (over its "
        "failing runs: the constraint group crossed first and when, the tracking error, the divergence time). "
        "*Below the range*: the first tested value already fails; *beyond the range*: every tested value holds.",
        "",
    ]
    for verdict in VERDICTS:
        md += [f"### Holds its {LABELS[verdict]}", "", *breaking_point_table(spec, rows, verdict), ""]
    n = spec.seeds
    k_min = math.ceil(spec.hold_fraction * n - 1e-9)
    also = f"; from {k_min}/{n}, ≥ {bp.lower_bound(k_min, n):.2f}" if k_min < n else ""
    md += [f"*Confidence.* With {n} seeds a value holds when at least {k_min} hold. From {n}/{n} holding, the "
           f"probability that a run holds is ≥ {bp.lower_bound(n, n):.2f} (95 %, one-sided Clopper-Pearson){also}. "
           f"A failing value with {k_min - 1}/{n} holding has a hold probability ≤ {bp.upper_bound(k_min - 1, n):.2f}. "
           "Every curve point below carries its two-sided 95 % Clopper-Pearson interval. The breaking points are "
           "statements about these seeds' worlds, located to the bisection's precision, not exact thresholds.", ""]
    md += ["## Event triggers", "", *trigger_table(spec, rows), ""]
    for a in spec.axes:
        md += [f"## {a.name}", ""]
        fig = plot_axis(out, spec, a, rows)
        if fig:
            md += [f"![{a.name}]({fig})", ""]
        md += ["Per value: seeds holding their constraints (C), tracking (T) and stability (S) with the 95 % "
               "Clopper-Pearson interval of each, and the tracking error after settling (median [10-90 %], diverged "
               "runs left out).", "",
               "| value | " + " | ".join(c.name for c in spec.controllers) + " |",
               "|---|" + "---|" * len(spec.controllers)]
        for x in sorted({float(r["x"]) for r in rows if r["part"] == a.name}):
            cells = [_value_cell(rows_at(axis_rows(rows, a.name, c.name), x)) for c in spec.controllers]
            md.append(f"| {fmt_value(x)} {a.unit} | " + " | ".join(cells) + " |")
        md.append("")
    if spec.crosses:
        md += ["## Crossed grids", ""]
        for cross in spec.crosses:
            fig = plot_cross(out, spec, cross, rows)
            md += [f"### {cross.name}", "", f"![{cross.name}]({fig})" if fig else "", ""]
    md += ["## Communication saved by AETM", "",
           "Transmissions per control call (both loops, all agents), AETM against time-driven triggering (1 per call), "
           "with the seeds holding their constraints at each level: does AETM still save, and does it still hold?", ""]
    md += _saved_table(spec, rows) + [""]
    if rejected:
        md += ["## Rejected cells", "", "| part | controller | values | seed | why |", "|---|---|---|---|---|"]
        for r in rejected:
            vals = f"{r['axis']} = {fmt_value(r['x'])}" + (f", {r['axis2']} = {fmt_value(r['y'])}" if r["axis2"] else "")
            md.append(f"| {r['part']} | {r['controller']} | {vals} | {r['seed']} | {r['message']} |")
        md.append("")
    if failed:
        md += ["## Runs that raised", "", "| key | message |", "|---|---|"]
        md += [f"| {r['key']} | {r['message']} |" for r in failed] + [""]
    path = out / "robustness.md"
    write_atomic(path, "\n".join(md))
    return path
