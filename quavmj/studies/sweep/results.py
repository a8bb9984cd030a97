"""A sweep's tables: the row journal, ``results.parquet``, the aggregate and the plots.

Rows are appended to ``rows.jsonl`` and fsynced as each run finishes (the journal is
the source of truth: a killed sweep loses no finished row, and a torn last line from
a crash is ignored); ``results.parquet`` is regenerated from it atomically.
"""

from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from quavmj.outputs.rundir.files import OutputWriteError, write_atomic, write_png_atomic

__all__ = ["Journal", "write_parquet", "aggregate", "write_aggregate", "plot_parameter", "UNITS"]

#: Axis labels of the headline metrics (prefix -> unit).
UNITS = {
    "rms_track_err": "m", "max_track_err": "m", "min_margin.p1": "m", "min_margin.p2": "m/s",
    "min_margin.att1": "rad", "min_margin.att2": "rad/s", "first_violation_s": "s",
    "rate_p": "transmissions / step", "rate_att": "transmissions / step", "triggers": "count",
    "saturated_steps": "steps", "wall_s": "s", "sim_s": "s",
}


def unit_of(metric: str) -> str:
    for prefix in sorted(UNITS, key=len, reverse=True):
        if metric.startswith(prefix):
            return UNITS[prefix]
    return "-"


class Journal:
    """``DIR/rows.jsonl``: one JSON row per finished run, appended and fsynced."""

    def __init__(self, path: Path):
        self.path = path
        self.rows: dict[str, dict] = {}
        if path.exists():
            for line in path.read_text().splitlines():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:  # a line torn by a kill: that run is simply redone
                    continue
                self.rows[row["key"]] = row
        self._fh = None

    def append(self, row: dict) -> None:
        """Append ``row`` (fsynced); a full disk is an OutputWriteError naming the journal (a torn
        last line is ignored when it is read again)."""
        line = json.dumps(row, allow_nan=False) + "\n"
        try:
            if self._fh is None:
                self._fh = self.path.open("a")
                if self._fh.tell() and not self.path.read_text().endswith("\n"):
                    self._fh.write("\n")  # after a torn line
            self._fh.write(line)
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as err:
            raise OutputWriteError(self.path, err, len(line)) from err
        self.rows[row["key"]] = row

    def close(self) -> None:
        """Close the journal file (reopened by the next :meth:`append`)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def _column_type(values: list):
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.bool_()
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.int64()
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return pa.float64()
    if not present:
        return pa.float64()
    return pa.string()


def write_parquet(path: Path, rows: Sequence[dict], columns: Sequence[str]) -> None:
    """``rows`` (flat dicts) as a parquet table with ``columns`` in order, written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {}
    for c in columns:
        values = [r.get(c) for r in rows]
        typ = _column_type(values)
        if typ == pa.string():
            values = [None if v is None else str(v) for v in values]
        arrays[c] = pa.array(values, type=typ)
    buf = io.BytesIO()
    pq.write_table(pa.table(arrays), buf)
    write_atomic(path, buf.getvalue())


# --------------------------------------------------------------------------------------------


def _stats(values: list[float]) -> dict[str, float]:
    x = np.asarray([v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))], float)
    if x.size == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "p5": math.nan, "p50": math.nan, "p95": math.nan}
    p5, p50, p95 = np.percentile(x, [5, 50, 95])
    return {"n": int(x.size), "mean": float(x.mean()), "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
            "p5": float(p5), "p50": float(p50), "p95": float(p95)}


def aggregate(rows: Sequence[dict], metrics: Sequence[str], groups: dict[str, Sequence[str]]) -> list[dict]:
    """Mean, std, p5, p50, p95 per metric over the completed runs, overall and per value of each
    grid axis (``groups``: axis name -> its columns). Failed and diverged runs are counted, not averaged."""
    done = [r for r in rows if r["status"] in ("ok", "violated")]
    numeric = [m for m in metrics if any(isinstance(r.get(m), (int, float)) for r in done)]
    out = []

    def block(by: str, value: str, subset: list[dict], total: int):
        for m in numeric:
            out.append({"group": by, "value": value, "metric": m, "runs": total, **_stats([float(r[m]) if r.get(m) is not None else None for r in subset])})

    block("all", "", done, len(rows))
    for axis, cols in groups.items():
        values: list[tuple] = []
        for r in rows:
            v = tuple(r.get(c) for c in cols)
            if v not in values:
                values.append(v)
        for v in values:
            label = ", ".join(map(str, v))
            members = [r for r in rows if tuple(r.get(c) for c in cols) == v]
            block(axis, label, [r for r in members if r in done], len(members))
    return out


def write_aggregate(out_dir: Path, table: list[dict], rows: Sequence[dict]) -> None:
    """``aggregate.csv`` (every group and metric) and ``aggregate.md`` (the same, readable)."""
    cols = ["group", "value", "metric", "runs", "n", "mean", "std", "p5", "p50", "p95"]
    lines = [",".join(cols)]
    for r in table:
        cells = []
        for c in cols:
            v = r[c]
            cells.append(f"{v:.6g}" if isinstance(v, float) else f'"{v}"' if isinstance(v, str) and "," in v else str(v))
        lines.append(",".join(cells))
    write_atomic(out_dir / "aggregate.csv", "\n".join(lines) + "\n")

    counts: dict[str, int] = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    md = ["# Sweep aggregate", "", "Runs by status: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())), "",
          "n = completed runs (ok or violated) the statistics are over; runs = all runs in the group.", ""]
    groups: dict[tuple, list[dict]] = {}
    for r in table:
        groups.setdefault((r["group"], r["value"]), []).append(r)
    for (g, v), items in groups.items():
        md += [f"## {g}" + (f" = {v}" if v else ""), "", "| metric | n/runs | mean | std | p5 | p50 | p95 |",
               "|---|---|---|---|---|---|---|"]
        for r in items:
            md.append(f"| {r['metric']} | {r['n']}/{r['runs']} | " + " | ".join(f"{r[c]:.4g}" for c in ("mean", "std", "p5", "p50", "p95")) + " |")
        md.append("")
    write_atomic(out_dir / "aggregate.md", "\n".join(md))


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in text)[:80]


def plot_parameter(out_dir: Path, axis: str, cols: Sequence[str], rows: Sequence[dict], metrics: Sequence[str]) -> Path | None:
    """One PNG per swept parameter: each headline metric vs the parameter, median with p5-p95 bars
    and every run as a dot. Categorical values (e.g. trigger modes) are spaced evenly."""
    from matplotlib.figure import Figure

    done = [r for r in rows if r["status"] in ("ok", "violated")]
    if not done or not metrics:
        return None
    values: list[tuple] = []
    for r in rows:
        v = tuple(r.get(c) for c in cols)
        if v not in values:
            values.append(v)
    numeric_x = len(cols) == 1 and all(isinstance(v[0], (int, float)) and not isinstance(v[0], bool) for v in values)
    if numeric_x:
        values.sort()
    xs = [float(v[0]) if numeric_x else i for i, v in enumerate(values)]
    fig = Figure(figsize=(4.2 * len(metrics), 3.6))
    axes = fig.subplots(1, len(metrics), squeeze=False)
    for ax, m in zip(axes[0], metrics):
        med, lo, hi = [], [], []
        for x, v in zip(xs, values):
            ys = [float(r[m]) for r in done if tuple(r.get(c) for c in cols) == v and r.get(m) is not None]
            if ys:
                ax.plot([x] * len(ys), ys, ".", color="0.6", ms=3, zorder=1)
                p5, p50, p95 = np.percentile(ys, [5, 50, 95])
            else:
                p5 = p50 = p95 = math.nan
            med.append(p50), lo.append(p50 - p5), hi.append(p95 - p50)
        ax.errorbar(xs, med, yerr=[lo, hi], fmt="o-" if numeric_x else "o", color="C0", capsize=3, zorder=2,
                    label="median, p5-p95")
        ax.set_xlabel(axis if numeric_x else axis + " (setting)")
        ax.set_ylabel(f"{m} [{unit_of(m)}]")
        if not numeric_x:
            ax.set_xticks(xs, [", ".join(map(str, v)) for v in values], rotation=30, ha="right", fontsize=7)
        elif len(xs) > 2 and min(xs) > 0 and max(xs) / min(xs) > 20:
            ax.set_xscale("log")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{axis}: {len(done)} completed runs", fontsize=9)
    fig.tight_layout()
    path = out_dir / f"plot_{_slug(axis)}.png"
    return write_png_atomic(fig, path)


#: The paper's Table 1 (QUAV 2 attitude-loop transmissions over 40 s / 40,000 steps; controllers/README.md §9).
PAPER_TABLE1_RATE = {"aetm": 0.33, "fixed": 0.36}


def plot_tradeoff(out_dir: Path, rows: Sequence[dict], x: str, y: str, color_by: Sequence[str] | None) -> Path | None:
    """Transmission rate vs tracking error, one dot per run, coloured by a grid axis; runs that
    crossed a constraint are crosses. On ``rate_att.agent1`` the paper's Table 1 rates are drawn."""
    from matplotlib.figure import Figure

    done = [r for r in rows if r["status"] in ("ok", "violated") and r.get(x) is not None and r.get(y) is not None]
    if not done:
        return None
    fig = Figure(figsize=(6.4, 4.4))
    ax = fig.subplots()
    labels: list[tuple] = []
    for r in done:
        v = tuple(r.get(c) for c in color_by) if color_by else ()
        if v not in labels:
            labels.append(v)
    for i, v in enumerate(labels):
        sel = [r for r in done if (tuple(r.get(c) for c in color_by) if color_by else ()) == v]
        for held, marker in ((True, "o"), (False, "x")):
            pts = [r for r in sel if bool(r.get("constraints_held", True)) == held]
            if pts:
                ax.plot([float(r[x]) for r in pts], [float(r[y]) for r in pts], marker, ls="", color=f"C{i % 10}", ms=5,
                        label=(", ".join(map(str, v)) or "runs") + ("" if held else " (constraint crossed)"))
    if y == "rate_att.agent1":
        for k, (name, rate) in enumerate(PAPER_TABLE1_RATE.items()):
            ax.axhline(rate, color="0.3", ls="--" if k == 0 else ":", lw=1, label=f"paper Table 1, {name} ({rate:.0%})")
    ax.set_xlabel(f"{x} [{unit_of(x)}]")
    ax.set_ylabel(f"{y} [{unit_of(y)}]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, title=", ".join(color_by) if color_by else None, title_fontsize=7)
    fig.tight_layout()
    path = out_dir / f"plot_{_slug(y)}_vs_{_slug(x)}.png"
    return write_png_atomic(fig, path)
