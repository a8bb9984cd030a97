"""The unit of every number a run writes into ``summary.json`` (its ``units`` table).

Every number is in SI units — m, m/s, rad, rad/s, N, s — in the files and in what the CLI prints;
counts are ``count``, ratios ``1``. A key's unit follows from its name: a suffix (``_s``, ``_m``,
``_N``, ``_steps``), the key itself, or, where the key alone is ambiguous (a constraint group's
margin), its parent and key. ``tests/simulation/test_lean_runs.py`` checks that every number of a run with the
network on (quick) and of one with every stage on (slow) has a unit here, so a new metric without one
fails.
"""

from __future__ import annotations

from typing import Any

__all__ = ["unit", "number_paths", "units_table"]

#: Keys whose unit depends on their parent table: ``min_margin.<group>`` (controllers/README.md §3),
#: a link's ends (the agents it joins).
BY_PATH = {"min_margin.p1": "m", "min_margin.p2": "m/s", "min_margin.att1": "rad", "min_margin.att2": "rad/s",
           "first_violation_s.p1": "s", "first_violation_s.p2": "s", "first_violation_s.att1": "s",
           "first_violation_s.att2": "s", "neighbour_links.from": "index", "neighbour_links.to": "index"}
#: Keys with a unit of their own.
BY_KEY = {
    "rms_track_err": "m", "max_track_err": "m", "meas_rms_pos_err": "m", "meas_rms_omega_err": "rad/s",
    "min_distance_t": "s", "settle_s_used": "s", "relative_speed": "m/s", "t": "s",
    "real_time_factor": "1", "rate_vs_time_driven": "1", "iet_at_period_fraction": "1", "seed": "1",
    "agent": "index", "quav": "index", "agents": "index", "n_agents": "count", "links": "count", "count": "count",
    "transmissions": "count", "delivered": "count", "dropped": "count", "dropped_capacity": "count",
    "lost": "count", "out_of_range": "count", "stale": "count", "sent": "count", "control_calls": "count",
    "contacts": "count", "episodes": "count", "triggers_p": "count", "triggers_att": "count",
    "steps": "steps", "saturated_steps": "steps", "rotor_saturated_steps": "steps",
}
SUFFIXES = (("_steps", "steps"), ("_s", "s"), ("_m", "m"), ("_N", "N"))


def unit(path: str) -> str | None:
    """The unit of the number at ``path`` (``agents[].min_margin.att1``), ``None`` if unknown."""
    parts = [p.removesuffix("[]") for p in path.split(".")]
    key = parts[-1]
    if len(parts) > 1 and f"{parts[-2]}.{key}" in BY_PATH:
        return BY_PATH[f"{parts[-2]}.{key}"]
    if key in BY_KEY:
        return BY_KEY[key]
    if key.startswith("triggers_"):  # a controller's own loop
        return "count"
    for suffix, u in SUFFIXES:
        if key.endswith(suffix):
            return u
    return None


def number_paths(tree: Any, path: str = "") -> set[str]:
    """Every path of ``tree`` that holds a number or ``null`` (list items as ``[]``)."""
    out: set[str] = set()
    if isinstance(tree, dict):
        for k, v in tree.items():
            out |= number_paths(v, f"{path}.{k}" if path else k)
    elif isinstance(tree, list):
        for v in tree:
            out |= number_paths(v, f"{path}[]")
    elif tree is None or (isinstance(tree, (int, float)) and not isinstance(tree, bool)):
        out.add(path)
    return out


def units_table(summary: dict) -> dict[str, str]:
    """``{path: unit}`` for every number of ``summary`` with a known unit, sorted by path."""
    return {p: u for p in sorted(number_paths(summary)) if (u := unit(p)) is not None}
