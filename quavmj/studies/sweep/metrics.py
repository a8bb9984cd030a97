"""A run's ``summary.json`` flattened into the scalar metric columns of a sweep's results.

Apart from the sweep file's parsing because the backends need only this (to turn each finished
run into a row), and the parser only :func:`metric_names` (to check a sweep's ``metrics``).
"""

from __future__ import annotations

from typing import Any

__all__ = ["GROUPS", "metric_names", "flatten_summary"]

GROUPS = ("p1", "p2", "att1", "att2")


#: The paper's controller's loops: their metrics are always present (None for other controllers).
PAPER_LOOPS = ("p", "att")


def metric_names(n: int, loops: tuple[str, ...] = PAPER_LOOPS) -> list[str]:
    """Every metric a row carries for ``n`` agents (``summary.json`` of docs/run-directory.md,
    flattened); ``loops`` are the controller's transmitted loops beyond the paper's two."""
    loops = PAPER_LOOPS + tuple(x for x in loops if x not in PAPER_LOOPS)
    names = ["constraints_held", "saturated", "sim_s", "wall_s"]
    per_agent = ["rms_track_err", "max_track_err"]
    per_agent += [f"min_margin.{g}" for g in GROUPS] + [f"first_violation_s.{g}" for g in GROUPS]
    per_agent += [f"triggers_{x}" for x in loops] + [f"rate_{x}" for x in loops] + ["saturated_steps"]
    for m in per_agent:
        names += [f"{m}.agent{i}" for i in range(n)]
    names += ["rms_track_err.max", "max_track_err.max"] + [f"rate_{x}.mean" for x in loops]
    names += [f"min_margin.{g}.min" for g in GROUPS]
    return names


def flatten_summary(summary: dict, n: int) -> dict[str, Any]:
    """``summary.json`` -> ``{metric: scalar}``; missing values are None. ``rate_* = triggers / steps``."""
    out: dict[str, Any] = {k: summary.get(k) for k in ("constraints_held", "saturated", "sim_s", "wall_s")}
    agents = summary.get("agents", [])
    loops = PAPER_LOOPS + tuple(sorted({k[9:] for a in agents for k in a if k.startswith("triggers_")} - set(PAPER_LOOPS)))
    for a in agents:
        i = a["agent"]
        for m in ("rms_track_err", "max_track_err", *(f"triggers_{x}" for x in loops), "saturated_steps"):
            out[f"{m}.agent{i}"] = a.get(m)
        for g in GROUPS:
            out[f"min_margin.{g}.agent{i}"] = a["min_margin"].get(g)
            out[f"first_violation_s.{g}.agent{i}"] = a["first_violation_s"].get(g)
        steps = a.get("steps") or 0
        for loop in loops:
            c = a.get(f"triggers_{loop}")
            out[f"rate_{loop}.agent{i}"] = (c / steps) if (c is not None and steps) else None

    def agg(fn, key):
        vals = [out.get(f"{key}.agent{i}") for i in range(n)]
        vals = [v for v in vals if v is not None]
        return fn(vals) if vals else None

    out["rms_track_err.max"] = agg(max, "rms_track_err")
    out["max_track_err.max"] = agg(max, "max_track_err")
    for loop in loops:
        out[f"rate_{loop}.mean"] = agg(lambda v: sum(v) / len(v), f"rate_{loop}")
    for g in GROUPS:
        out[f"min_margin.{g}.min"] = agg(min, f"min_margin.{g}")
    return {k: out.get(k) for k in metric_names(n, loops)}
