"""The robustness atlas's report: ``DIR/robustness.md`` and its figures, from the study's table only.

Every number here is computed from the rows of ``results.parquet`` (the :class:`StudyResult`'s
``rows``) and ``sessions.jsonl``: hold fractions and their Clopper-Pearson bounds, breaking points
(:mod:`quavmj.studies.breaking_point`), medians and 10-90 % bands of the tracking error, the
heat maps of the crossed grids, and the transmissions AETM saves against time-driven triggering.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from quavmj.outputs.files import write_atomic, write_png_atomic
from quavmj.studies import breaking_point as bp

if TYPE_CHECKING:
    from quavmj.studies.robustness import StudyResult
    from quavmj.studies.robustness_spec import Axis, StudySpec

__all__ = ["write_report", "breaking_points", "format_breaking_point", "headline_figure"]

VALID = ("ok", "violated", "diverged")

#: Marker and line style per controller, so that controllers with the same curve stay visible.
STYLES = (("o", "-"), ("s", "--"), ("^", "-."), ("D", ":"), ("v", "-"), ("P", "--"), ("X", "-."))


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in text).strip("_").lower()[:60]


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def _axis_rows(rows: Sequence[dict], axis: str, controller: str) -> list[dict]:
    return [r for r in rows if r["part"] == axis and r["controller"] == controller]


def breaking_points(spec: StudySpec, rows: Sequence[dict]) -> dict[tuple[str, str], bp.Bracket]:
    """(axis, controller) -> its bracket, from the rows of that axis (grid and bisection)."""
    return {(a.name, c.name): bp.bracket(bp.levels(_axis_rows(rows, a.name, c.name)), spec.hold_fraction)
            for a in spec.axes for c in spec.controllers}  # fmt: skip


def format_breaking_point(axis: Axis, br: bp.Bracket) -> str:
    """One table cell: the breaking point with its bracket and how many seeds held there."""
    u = f" {axis.unit}" if axis.unit else ""
    if br.lo is None and br.hi is None:
        return "no valid runs"
    if br.where == "beyond":
        return f"beyond the range (≥ {_fmt(br.lo.value)}{u}; {br.lo.held}/{br.lo.n} held there)"
    if br.where == "below":
        return f"below the range (< {_fmt(br.hi.value)}{u}; {br.hi.held}/{br.hi.n} held there)"
    flag = "; holds again above" if br.non_monotone else ""
    return (f"{_fmt(br.lo.value)}{u} ({br.lo.held}/{br.lo.n} held; fails at {_fmt(br.hi.value)}: "
            f"{br.hi.held}/{br.hi.n}){flag}")  # fmt: skip


def _stats(values: list[float]) -> tuple[float, float, float]:
    if not values:
        return math.nan, math.nan, math.nan
    p10, p50, p90 = np.percentile(values, [10, 50, 90])
    return float(p10), float(p50), float(p90)


def _plot_axis(out: Path, spec: StudySpec, axis: Axis, rows: Sequence[dict]) -> str | None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.6, 3.6))
    ax_hold, ax_err = fig.subplots(1, 2)
    drawn = False
    for i, c in enumerate(spec.controllers):
        mine = _axis_rows(rows, axis.name, c.name)
        lv = bp.levels(mine)
        if not lv:
            continue
        drawn = True
        xs = [level.value for level in lv]
        marker, line = STYLES[i % len(STYLES)]
        style = dict(color=f"C{i}", marker=marker, ls=line, ms=5 - 0.6 * (i % 4), mfc="none", label=c.name)
        ax_hold.plot(xs, [level.held / level.n for level in lv], **style)
        bands = [_stats([float(r["max_err"]) for r in mine if float(r["x"]) == x and r["status"] in VALID
                         and r.get("max_err") is not None and r["status"] != "diverged"]) for x in xs]  # fmt: skip
        ax_err.plot(xs, [b[1] for b in bands], **style)
        ax_err.fill_between(xs, [b[0] for b in bands], [b[2] for b in bands], color=f"C{i}", alpha=0.15, lw=0)
    if not drawn:
        return None
    ax_hold.axhline(spec.hold_fraction, color="0.4", ls=":", lw=1)
    ax_hold.set_ylim(-0.05, 1.05)
    ax_hold.set_ylabel("fraction of seeds holding every constraint")
    ax_err.set_ylabel("max tracking error after settling [m]\n(median, 10-90 %; diverged runs left out)")
    ax_err.set_yscale("log")
    for ax in (ax_hold, ax_err):
        ax.set_xlabel(f"{axis.name} [{axis.unit}]" if axis.unit else axis.name)
        if axis.spacing == "log":
            ax.set_xscale("log")
        ax.grid(alpha=0.3)
    ax_hold.legend(fontsize=7)
    fig.suptitle(f"{axis.name}: {spec.seeds} seeds per value, {spec.duration:g} s runs", fontsize=9)
    fig.tight_layout()
    name = f"fig_axis_{_slug(axis.name)}.png"
    write_png_atomic(fig, out / name)
    return name


def headline_figure(spec: StudySpec, rows: Sequence[dict], axes: Sequence[str], path: Path) -> Path:
    """One panel per axis in ``axes``: the fraction of seeds holding against the value, per controller
    (docs/studies/robustness.md; the same numbers as the report's tolerance curves)."""
    from matplotlib.figure import Figure

    cols = min(len(axes), 3)
    rows_n = math.ceil(len(axes) / cols)
    fig = Figure(figsize=(3.6 * cols, 2.9 * rows_n))
    panels = fig.subplots(rows_n, cols, squeeze=False).ravel()
    for ax, name in zip(panels, axes):
        axis = spec.axis(name)
        for i, c in enumerate(spec.controllers):
            lv = bp.levels(_axis_rows(rows, name, c.name))
            if lv:
                marker, line = STYLES[i % len(STYLES)]
                ax.plot([x.value for x in lv], [x.held / x.n for x in lv], color=f"C{i}", marker=marker, ls=line,
                        ms=4.5 - 0.6 * (i % 4), mfc="none", label=c.name)  # fmt: skip
        ax.axhline(spec.hold_fraction, color="0.4", ls=":", lw=1)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(f"{name} [{axis.unit}]" if axis.unit else name, fontsize=8)
        if axis.spacing == "log":
            ax.set_xscale("log")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    for ax in panels[len(axes):]:
        ax.set_visible(False)
    panels[0].set_ylabel("fraction of seeds holding", fontsize=8)
    panels[0].legend(fontsize=7)
    fig.suptitle(f"{spec.name}: {spec.seeds} seeds per value, {spec.duration:g} s runs", fontsize=9)
    fig.tight_layout()
    return write_png_atomic(fig, path)


def _cross_grid(rows: Sequence[dict], part: str, controller: str, xs, ys, key: str = "held"):
    grid = np.full((len(ys), len(xs)), np.nan)
    counts = [["" for _ in xs] for _ in ys]
    for iy, y in enumerate(ys):
        for ix, x in enumerate(xs):
            sel = [r for r in rows if r["part"] == part and r["controller"] == controller and float(r["x"]) == x
                   and float(r["y"]) == y and r["status"] in VALID]  # fmt: skip
            if not sel:
                continue
            if key == "held":
                held = sum(r["status"] == "ok" for r in sel)
                grid[iy, ix] = held / len(sel)
                counts[iy][ix] = f"{held}/{len(sel)}"
            else:
                vals = [float(r[key]) for r in sel if r.get(key) is not None]
                grid[iy, ix] = float(np.mean(vals)) if vals else np.nan
    return grid, counts


def _plot_cross(out: Path, spec: StudySpec, cross, rows: Sequence[dict]) -> str | None:
    from matplotlib.figure import Figure

    xs, ys = cross.values
    ax_x, ax_y = spec.axis(cross.axes[0]), spec.axis(cross.axes[1])
    k = len(spec.controllers)
    fig = Figure(figsize=(3.0 * k + 1.0, 3.2))
    axes = fig.subplots(1, k, squeeze=False)[0]
    image = None
    for ax, c in zip(axes, spec.controllers):
        grid, counts = _cross_grid(rows, cross.name, c.name, xs, ys)
        image = ax.imshow(grid, origin="lower", vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
        for iy in range(len(ys)):
            for ix in range(len(xs)):
                ax.text(ix, iy, counts[iy][ix], ha="center", va="center", fontsize=6)
        ax.set_xticks(range(len(xs)), [_fmt(x) for x in xs], fontsize=7)
        ax.set_yticks(range(len(ys)), [_fmt(y) for y in ys], fontsize=7)
        ax.set_xlabel(f"{ax_x.name} [{ax_x.unit}]", fontsize=7)
        ax.set_title(c.name, fontsize=8)
    axes[0].set_ylabel(f"{ax_y.name} [{ax_y.unit}]", fontsize=7)
    if image is not None:
        fig.colorbar(image, ax=list(axes), label="fraction of seeds holding", shrink=0.9)
    fig.suptitle(f"{cross.name}: seeds holding every constraint", fontsize=9)
    name = f"fig_cross_{_slug(cross.name)}.png"
    write_png_atomic(fig, out / name)
    return name


def _rate(rows: Sequence[dict], **where) -> tuple[float | None, int, int]:
    """Mean transmission rate (per control call) and held/valid counts of the matching rows."""
    sel = [r for r in rows if r["status"] in VALID and all(r.get(k) == v for k, v in where.items())]
    rates = [float(r["rate"]) for r in sel if r.get("rate") is not None]
    return (float(np.mean(rates)) if rates else None), sum(r["status"] == "ok" for r in sel), len(sel)


def _saved_table(spec: StudySpec, rows: Sequence[dict]) -> list[str]:
    """AETM's transmissions against time-driven's at each level of the communication axes and cross."""
    names = {c.name for c in spec.controllers}
    if not {"AETM", "time"} <= names:
        return ["(the study has no AETM and time-driven controllers to compare)"]
    md = ["| where | value | AETM rate | time-driven rate | saved | AETM held | time-driven held |", "|---|---|---|---|---|---|---|"]
    comm = [a for a in spec.axes if any(k.startswith("network.") for k in a.keys) or a.knob == "burst_loss"]
    for axis in comm:
        for x in sorted({float(r["x"]) for r in rows if r["part"] == axis.name}):
            ra, ha, na = _rate(rows, part=axis.name, controller="AETM", x=x)
            rt, ht, nt = _rate(rows, part=axis.name, controller="time", x=x)
            if not (na and nt):  # a bisection value of one of them only
                continue
            md.append(_saved_row(axis.name, f"{_fmt(x)} {axis.unit}", ra, rt, ha, na, ht, nt))
    for cross in spec.crosses:
        ua, ub = spec.axis(cross.axes[0]).unit, spec.axis(cross.axes[1]).unit
        if not any(spec.axis(n) in comm for n in cross.axes):
            continue
        for x in cross.values[0]:
            for y in cross.values[1]:
                ra, ha, na = _rate(rows, part=cross.name, controller="AETM", x=x, y=y)
                rt, ht, nt = _rate(rows, part=cross.name, controller="time", x=x, y=y)
                md.append(_saved_row(cross.name, f"{_fmt(x)} {ua}, {_fmt(y)} {ub}", ra, rt, ha, na, ht, nt))
    return md


def _saved_row(where: str, value: str, ra, rt, ha, na, ht, nt) -> str:
    saved = f"{1 - ra / rt:.0%}" if ra is not None and rt else "-"
    fa = f"{ra:.3f}" if ra is not None else "-"
    ft = f"{rt:.3f}" if rt is not None else "-"
    return f"| {where} | {value} | {fa} | {ft} | {saved} | {ha}/{na} | {ht}/{nt} |"


def write_report(result: StudyResult) -> Path:
    """Write ``robustness.md`` and its figures into the study's directory; its path."""
    from quavmj.studies.robustness import sessions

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
        f"- {spec.seeds} seeds per cell, shared by every controller (paired); {spec.duration:g} s runs, tracking error after "
        f"{spec.settle_s:g} s; base scenario `{spec.base_label}`.",
        f"- Compute: {compute:.0f} s of runs; wall time {wall:.0f} s over {len(sess)} invocation(s) on "
        f"{', '.join(map(str, workers))} worker(s) ({', '.join(backends)}).",
        f"- A run *holds* when it crosses no constraint and does not diverge; a value holds when ≥ {spec.hold_fraction:.0%} "
        f"of its seeds hold. The breaking point is the largest tested value up to which every tested value holds, "
        f"bisected to within {spec.precision:.0%} (or one quantum) in at most {spec.max_rounds} rounds.",
        "",
        "## Breaking points",
        "",
        "| axis | " + " | ".join(c.name for c in spec.controllers) + " |",
        "|---|" + "---|" * len(spec.controllers),
    ]  # fmt: skip
    brackets = breaking_points(spec, rows)
    for a in spec.axes:
        md.append(f"| {a.name} [{a.unit}] | " + " | ".join(format_breaking_point(a, brackets[(a.name, c.name)]) for c in spec.controllers) + " |")
    n = spec.seeds
    k_min = math.ceil(spec.hold_fraction * n - 1e-9)
    also = f"; from {k_min}/{n}, ≥ {bp.lower_bound(k_min, n):.2f}" if k_min < n else ""
    md += ["", f"*Confidence.* With {n} seeds a value holds when at least {k_min} hold. From {n}/{n} holding, the "
           f"probability that a run holds is ≥ {bp.lower_bound(n, n):.2f} (95 %, one-sided Clopper-Pearson){also}. "
           f"A failing value with {k_min - 1}/{n} holding has a hold probability ≤ {bp.upper_bound(k_min - 1, n):.2f}. "
           "The breaking points are therefore statements about these seeds' worlds, located to the bisection's "
           "precision, not exact thresholds.", ""]  # fmt: skip
    for a in spec.axes:
        md += [f"## {a.name}", ""]
        fig = _plot_axis(out, spec, a, rows)
        if fig:
            md += [f"![{a.name}]({fig})", ""]
        md += ["| value | " + " | ".join(f"{c.name}: held, max err median [10-90 %] (mm)" for c in spec.controllers) + " |",
               "|---|" + "---|" * len(spec.controllers)]  # fmt: skip
        for x in sorted({float(r["x"]) for r in rows if r["part"] == a.name}):
            cells = []
            for c in spec.controllers:
                sel = [r for r in _axis_rows(rows, a.name, c.name) if float(r["x"]) == x and r["status"] in VALID]
                errs = [float(r["max_err"]) * 1e3 for r in sel if r.get("max_err") is not None and r["status"] != "diverged"]
                p10, p50, p90 = _stats(errs)
                err = f"{p50:.1f} [{p10:.1f}-{p90:.1f}]" if errs else "-"
                cells.append(f"{sum(r['status'] == 'ok' for r in sel)}/{len(sel)}, {err}" if sel else "-")
            md.append(f"| {_fmt(x)} {a.unit} | " + " | ".join(cells) + " |")
        md.append("")
    if spec.crosses:
        md += ["## Crossed grids", ""]
        for cross in spec.crosses:
            fig = _plot_cross(out, spec, cross, rows)
            md += [f"### {cross.name}", "", f"![{cross.name}]({fig})" if fig else "", ""]
    md += ["## Communication saved by AETM", "",
           "Transmissions per control call (both loops, all agents), AETM against time-driven triggering (1 per call), "
           "with the seeds holding at each level: does AETM still save, and does it still hold?", ""]  # fmt: skip
    md += _saved_table(spec, rows) + [""]
    if rejected:
        md += ["## Rejected cells", "", "| part | controller | values | seed | why |", "|---|---|---|---|---|"]
        for r in rejected:
            vals = f"{r['axis']} = {_fmt(r['x'])}" + (f", {r['axis2']} = {_fmt(r['y'])}" if r["axis2"] else "")
            md.append(f"| {r['part']} | {r['controller']} | {vals} | {r['seed']} | {r['message']} |")
        md.append("")
    if failed:
        md += ["## Runs that raised", "", "| key | message |", "|---|---|"]
        md += [f"| {r['key']} | {r['message']} |" for r in failed] + [""]
    path = out / "robustness.md"
    write_atomic(path, "\n".join(md))
    return path
