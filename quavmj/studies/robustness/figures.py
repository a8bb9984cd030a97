"""The robustness atlas's figures: hold fractions along an axis per verdict (with Clopper-Pearson intervals), the
headline figure of the docs, and the crossed grids. Numbers come from the study's rows only."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from quavmj.outputs.rundir.files import write_png_atomic
from quavmj.studies.robustness import breaking_point as bp
from quavmj.studies.robustness.selection import axis_rows, fmt_value, rows_at, slug, spread
from quavmj.studies.robustness.spec import Axis, StudySpec
from quavmj.studies.robustness.verdicts import LABELS, VERDICTS

#: Marker and line style per controller, so that controllers with the same curve stay visible.
STYLES = (("o", "-"), ("s", "--"), ("^", "-."), ("D", ":"), ("v", "-"), ("P", "--"), ("X", "-."))


def _hold_curve(ax, lv: list[bp.Level], i: int, label: str, ms: float) -> None:
    """One controller's hold fractions with their two-sided 95 % Clopper-Pearson intervals."""
    xs = [level.value for level in lv]
    ys = [level.held / level.n for level in lv]
    ci = [bp.interval(level.held, level.n) for level in lv]
    marker, line = STYLES[i % len(STYLES)]
    ax.errorbar(xs, ys, yerr=[[y - c[0] for y, c in zip(ys, ci)], [c[1] - y for y, c in zip(ys, ci)]],
                color=f"C{i}", marker=marker, ls=line, ms=ms, mfc="none", capsize=2, elinewidth=0.7, label=label)


def _style_axis(ax, axis: Axis, fontsize: int = 8) -> None:
    ax.set_xlabel(f"{axis.name} [{axis.unit}]" if axis.unit else axis.name, fontsize=fontsize)
    if axis.spacing == "log":
        ax.set_xscale("log")
    ax.grid(alpha=0.3)


def plot_axis(out: Path, spec: StudySpec, axis: Axis, rows: Sequence[dict]) -> str | None:
    """``DIR/fig_axis_<axis>.png``: per verdict, each controller's hold fraction along ``axis`` (95 %
    Clopper-Pearson), and the tracking error after settling; the file name, None when there is nothing to
    draw."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(14.0, 3.4))
    panels = fig.subplots(1, len(VERDICTS) + 1)
    drawn = False
    for i, c in enumerate(spec.controllers):
        mine = axis_rows(rows, axis.name, c.name)
        for ax, verdict in zip(panels, VERDICTS):
            lv = bp.levels(mine, verdict)
            if lv:
                drawn = True
                _hold_curve(ax, lv, i, c.name, 5 - 0.6 * (i % 4))
        xs = [level.value for level in bp.levels(mine, "holds_stability")]
        if xs:
            bands = [spread([float(r["max_err"]) for r in rows_at(mine, x) if r.get("max_err") is not None
                             and r["status"] != "diverged"]) for x in xs]
            marker, line = STYLES[i % len(STYLES)]
            panels[-1].plot(xs, [b[1] for b in bands], color=f"C{i}", marker=marker, ls=line, ms=5 - 0.6 * (i % 4),
                            mfc="none", label=c.name)
            panels[-1].fill_between(xs, [b[0] for b in bands], [b[2] for b in bands], color=f"C{i}", alpha=0.15, lw=0)
    if not drawn:
        return None
    for ax, verdict in zip(panels, VERDICTS):
        ax.axhline(spec.hold_fraction, color="0.4", ls=":", lw=1)
        ax.set_ylim(-0.05, 1.05)
        ax.set_title(f"holds its {LABELS[verdict]}", fontsize=9)
        _style_axis(ax, axis)
    panels[0].set_ylabel("fraction of seeds holding\n(95 % Clopper-Pearson)", fontsize=8)
    panels[-1].axhline(spec.tracking_tol, color="0.4", ls=":", lw=1)
    panels[-1].set_ylabel("max tracking error after settling [m]\n(median, 10-90 %; diverged left out)", fontsize=8)
    panels[-1].set_yscale("log")
    _style_axis(panels[-1], axis)
    panels[0].legend(fontsize=7)
    fig.suptitle(f"{axis.name}: {spec.seeds} seeds per value, {spec.duration:g} s runs", fontsize=9)
    fig.tight_layout()
    name = f"fig_axis_{slug(axis.name)}.png"
    write_png_atomic(fig, out / name)
    return name


def headline_figure(spec: StudySpec, rows: Sequence[dict], axes: Sequence[str], path: Path) -> Path:
    """A row of panels per verdict, a column per axis in ``axes``: the fraction of seeds holding
    that verdict against the value, per controller, with 95 % Clopper-Pearson intervals (the same
    numbers as the report's curves)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(3.3 * len(axes), 2.6 * len(VERDICTS)))
    grid = fig.subplots(len(VERDICTS), len(axes), squeeze=False)
    for row_i, verdict in enumerate(VERDICTS):
        for col, name in enumerate(axes):
            ax, axis = grid[row_i, col], spec.axis(name)
            for i, c in enumerate(spec.controllers):
                lv = bp.levels(axis_rows(rows, name, c.name), verdict)
                if lv:
                    _hold_curve(ax, lv, i, c.name, 4.5 - 0.6 * (i % 4))
            ax.axhline(spec.hold_fraction, color="0.4", ls=":", lw=1)
            ax.set_ylim(-0.05, 1.05)
            _style_axis(ax, axis, 7)
            ax.tick_params(labelsize=7)
            if col == 0:
                ax.set_ylabel(f"holds its {LABELS[verdict]}", fontsize=8)
    grid[0, 0].legend(fontsize=6)
    fig.suptitle(f"{spec.name}: fraction of {spec.seeds} seeds holding each verdict, {spec.duration:g} s runs",
                 fontsize=9)
    fig.tight_layout()
    return write_png_atomic(fig, path)


def _cross_grid(rows: Sequence[dict], part: str, controller: str, xs, ys, verdict: str):
    grid = np.full((len(ys), len(xs)), np.nan)
    counts = [["" for _ in xs] for _ in ys]
    for iy, y in enumerate(ys):
        for ix, x in enumerate(xs):
            sel = [r for r in rows if r["part"] == part and r["controller"] == controller and float(r["x"]) == x
                   and float(r["y"]) == y and r.get(verdict) is not None]
            if sel:
                held = sum(bool(r[verdict]) for r in sel)
                grid[iy, ix] = held / len(sel)
                counts[iy][ix] = f"{held}/{len(sel)}"
    return grid, counts


def plot_cross(out: Path, spec: StudySpec, cross, rows: Sequence[dict]) -> str | None:
    """``DIR/fig_cross_<cross>.png``: per verdict and controller, the fraction of seeds holding on the
    crossed grid, each cell labelled with its counts; the file name."""
    from matplotlib.figure import Figure

    xs, ys = cross.values
    ax_x, ax_y = spec.axis(cross.axes[0]), spec.axis(cross.axes[1])
    k = len(spec.controllers)
    fig = Figure(figsize=(3.0 * k + 1.0, 3.0 * len(VERDICTS)))
    panels = fig.subplots(len(VERDICTS), k, squeeze=False)
    image = None
    for row_i, verdict in enumerate(VERDICTS):
        for ax, c in zip(panels[row_i], spec.controllers):
            grid, counts = _cross_grid(rows, cross.name, c.name, xs, ys, verdict)
            image = ax.imshow(grid, origin="lower", vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
            for iy in range(len(ys)):
                for ix in range(len(xs)):
                    ax.text(ix, iy, counts[iy][ix], ha="center", va="center", fontsize=6)
            ax.set_xticks(range(len(xs)), [fmt_value(x) for x in xs], fontsize=7)
            ax.set_yticks(range(len(ys)), [fmt_value(y) for y in ys], fontsize=7)
            ax.set_xlabel(f"{ax_x.name} [{ax_x.unit}]", fontsize=7)
            ax.set_title(f"{c.name}: {LABELS[verdict]}", fontsize=8)
        panels[row_i, 0].set_ylabel(f"{ax_y.name} [{ax_y.unit}]", fontsize=7)
    if image is not None:
        fig.colorbar(image, ax=list(panels.ravel()), label="fraction of seeds holding", shrink=0.6)
    fig.suptitle(f"{cross.name}: seeds holding each verdict", fontsize=9)
    name = f"fig_cross_{slug(cross.name)}.png"
    write_png_atomic(fig, out / name)
    return name


