"""One robustness run's row: its ``summary.json`` reduced to run-level scalars (worst agent).

The sweep's rows keep every agent (:mod:`quavmj.studies.sweep.metrics`); the atlas compares
formations of 4 to 64 agents, so its columns are the formation's worst case and its totals.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from quavmj.studies.sweep.metrics import GROUPS

__all__ = ["row_metrics", "run_metrics", "COLUMNS"]

_AT = re.compile(r"at t = ([0-9.eE+-]+) s")

#: The fixed columns (per-loop ones are added for the loops a controller transmits).
COLUMNS = ("fail_t", "max_err", "rms_err", *(f"margin_{g}" for g in GROUPS), *(f"first_violation_{g}" for g in GROUPS),
           "tx", "calls", "rate", "delivered", "nbr_sent", "nbr_delivered", "min_distance", "collisions",
           "saturated_steps", "rotor_saturated_steps", "sim_s", "wall_s")


def _min(values) -> Any:
    vals = [v for v in values if v is not None]
    return min(vals) if vals else None


def row_metrics(summary: dict, n: int) -> dict[str, Any]:
    """The atlas's columns of a study row (the backends' ``metrics_of``; ``n`` is not needed: the
    columns are already the formation's worst case and totals)."""
    return run_metrics(summary)


def run_metrics(summary: dict) -> dict[str, Any]:
    """``summary.json`` -> the atlas's columns (None where the run has no such quantity)."""
    agents = summary.get("agents", [])
    out: dict[str, Any] = dict.fromkeys(COLUMNS)
    match = _AT.search(summary.get("message") or "")
    out["fail_t"] = float(match.group(1)) if match and summary.get("status") != "ok" else None
    out["max_err"] = max((a["max_track_err"] for a in agents if a.get("max_track_err") is not None), default=None)
    out["rms_err"] = max((a["rms_track_err"] for a in agents if a.get("rms_track_err") is not None), default=None)
    for g in GROUPS:
        out[f"margin_{g}"] = _min(a["min_margin"].get(g) for a in agents)
        out[f"first_violation_{g}"] = _min(a["first_violation_s"].get(g) for a in agents)
    loops = sorted({loop for a in agents for loop in a.get("events", {})})
    tx = calls = 0
    delivered: int | None = None
    for loop in loops:
        ev = [a["events"][loop] for a in agents if loop in a.get("events", {})]
        t = sum(e["transmissions"] for e in ev)
        c = sum(e["control_calls"] for e in ev)
        out[f"tx_{loop}"] = t
        # the trigger's inter-event times over the formation: median of the agents' medians, the
        # lowest 5th percentile and minimum, the mean fraction at one control period (Zeno-like)
        for col, key, pick in (("iet_median", "iet_median_s", np.median), ("iet_p5", "iet_p5_s", min),
                               ("iet_min", "iet_min_s", min), ("iet_at_period", "iet_at_period_fraction", np.mean)):
            vals = [e[key] for e in ev if e.get(key) is not None]
            out[f"{col}_{loop}"] = float(pick(vals)) if vals else None
        out[f"rate_{loop}"] = t / c if c else None
        d = [e["delivered"] for e in ev if "delivered" in e]
        out[f"delivered_{loop}"] = sum(d) if d else None
        tx, calls = tx + t, calls + c
        if d:
            delivered = (delivered or 0) + sum(d)
    out["tx"], out["calls"] = tx, calls
    out["rate"] = tx / calls if calls else None
    out["delivered"] = delivered
    links = (summary.get("network") or {}).get("neighbour_links") or []
    if links:
        out["nbr_sent"] = sum(x["sent"] for x in links)
        out["nbr_delivered"] = sum(x["delivered"] for x in links)
    coll = summary.get("collisions")
    if isinstance(coll, dict):
        out["min_distance"] = coll.get("min_distance_m")
        out["collisions"] = coll.get("count")
    out["saturated_steps"] = sum(a.get("saturated_steps") or 0 for a in agents)
    rotor = [sum(a["rotor_saturated_steps"]) for a in agents if a.get("rotor_saturated_steps") is not None]
    out["rotor_saturated_steps"] = sum(rotor) if rotor else None
    out["sim_s"], out["wall_s"] = summary.get("sim_s"), summary.get("wall_s")
    return out
