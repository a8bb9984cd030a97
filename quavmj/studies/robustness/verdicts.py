"""What one robustness run holds: its constraints, its tracking, its stability.

Defined once, here, from the run's own metrics (:mod:`quavmj.studies.robustness.metrics`), never
from its exit status alone (the study does not set ``safety.strict``: a run that crosses a bound
goes on, so that its tracking and whether it diverges are measured too):

* **holds_constraints**: no constraint group (position, velocity, attitude, rate) was crossed by
  any agent at any step (every ``first_violation_<group>`` is empty) and the run did not diverge;
* **holds_tracking**: it did not diverge and its tracking error after settling (``max_err``: the
  worst agent's largest error after ``settle_s``) is at most the study's ``tracking_tol``;
* **holds_stability**: it did not diverge (the envelope check did not stop it).

A run that failed to run (raised) or that the scenario rejected has no verdict (None): it counts
neither way. The *failure mode* of a run that does not hold is what broke first: the constraint
group crossed first and when, and the divergence time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from quavmj.studies.sweep.metrics import GROUPS

__all__ = ["VERDICTS", "VALID", "LABELS", "GROUP_NAMES", "verdicts", "first_crossing", "failure_mode", "tracking_error"]

#: The three verdicts, the order of the report's columns and figures.
VERDICTS = ("holds_constraints", "holds_tracking", "holds_stability")
LABELS = {"holds_constraints": "constraints", "holds_tracking": "tracking", "holds_stability": "stability"}
#: The constraint groups of ``first_violation_<group>`` (quavmj.simulation.stages.measure).
GROUP_NAMES = {"p1": "position", "p2": "velocity", "att1": "attitude", "att2": "body rate"}
#: Statuses of a run that ran to a verdict (failed: raised; rejected: not a valid scenario).
VALID = ("ok", "violated", "diverged")


def _num(value: Any) -> float | None:
    """A metric as a float, None for a missing one (None or NaN: the parquet's nulls)."""
    if value is None:
        return None
    v = float(value)
    return None if math.isnan(v) else v


def first_crossing(row: Mapping[str, Any]) -> tuple[str, float] | None:
    """The constraint group crossed first and when [s], or None if none was."""
    times = [(t, g) for g in GROUPS if (t := _num(row.get(f"first_violation_{g}"))) is not None]
    if not times:
        return None
    t, g = min(times)
    return g, t


def tracking_error(row: Mapping[str, Any]) -> float | None:
    """The run's tracking error after settling [m] (worst agent), as the tracking verdict reads it."""
    return _num(row.get("max_err"))


def verdicts(row: Mapping[str, Any], tracking_tol: float) -> dict[str, bool | None]:
    """The three verdicts of one run (module docstring); all None for a run without one."""
    if row.get("status") not in VALID:
        return dict.fromkeys(VERDICTS)
    stable = row["status"] != "diverged"
    err = tracking_error(row)
    return {
        "holds_constraints": stable and first_crossing(row) is None,
        "holds_tracking": stable and err is not None and err <= tracking_tol,
        "holds_stability": stable,
    }


def failure_mode(row: Mapping[str, Any]) -> dict[str, Any]:
    """What broke in one run: ``crossed`` (group, t) or None, ``diverged_t`` [s] or None, ``max_err`` [m]."""
    diverged = row.get("status") == "diverged"
    return {"crossed": first_crossing(row), "diverged_t": _num(row.get("fail_t")) if diverged else None,
            "max_err": tracking_error(row), "diverged": diverged}
