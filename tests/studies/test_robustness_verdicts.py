"""The atlas's three verdicts (constraints, tracking, stability) and their breaking points.

Pure tests on constructed rows (a crossing run does not hold its constraints, a diverging one not
its stability, one above ``tracking_tol`` not its tracking; three breaking points of a constructed
table with their failure modes and the bisection that follows each), the two-sided Clopper-Pearson
interval against its closed forms, and the report's tables re-derived from the rows by hand.
"""

from __future__ import annotations

import pytest

from quavmj.studies.robustness import bisection_cells
from quavmj.studies.robustness import breaking_point as bp
from quavmj.studies.robustness.report import (
    breaking_point_table,
    failure_text,
    format_breaking_point,
)
from quavmj.studies.robustness.spec import parse_study
from quavmj.studies.robustness.verdicts import VERDICTS, first_crossing, verdicts

TOL = 0.1
NONE = {f"first_violation_{g}": None for g in ("p1", "p2", "att1", "att2")}


def _run(status="ok", max_err=0.01, fail_t=None, **crossed) -> dict:
    row = {"status": status, "max_err": max_err, "fail_t": fail_t, **NONE}
    row.update({f"first_violation_{g}": t for g, t in crossed.items()})
    return row


def test_a_run_that_ran_ok_but_crossed_a_bound_does_not_hold_its_constraints():
    """The old bug: status "ok" (safety.strict off) counted as holding although a bound was crossed."""
    v = verdicts(_run("ok", att2=1.25), TOL)
    assert v == {"holds_constraints": False, "holds_tracking": True, "holds_stability": True}
    assert verdicts(_run("ok"), TOL) == dict.fromkeys(VERDICTS, True)


def test_a_diverging_run_holds_nothing():
    v = verdicts(_run("diverged", max_err=None, fail_t=3.2, att2=1.0, att1=2.0), TOL)
    assert v == dict.fromkeys(VERDICTS, False)
    # diverged before any bound was crossed: still not holding its constraints (it stopped)
    assert verdicts(_run("diverged", max_err=0.01, fail_t=0.5), TOL)["holds_constraints"] is False


@pytest.mark.parametrize("err, holds", [(0.05, True), (0.1, True), (0.1000001, False), (3.6, False), (None, False),
                                        (float("nan"), False)])
def test_a_run_above_the_tracking_tolerance_does_not_hold_its_tracking(err, holds):
    v = verdicts(_run("ok", max_err=err), TOL)
    assert v["holds_tracking"] is holds and v["holds_constraints"] and v["holds_stability"]


@pytest.mark.parametrize("status", ["failed", "rejected", None])
def test_a_run_that_did_not_run_has_no_verdict_and_counts_neither_way(status):
    assert verdicts(_run(status), TOL) == dict.fromkeys(VERDICTS)
    rows = [{"x": 1.0, **_run(), **verdicts(_run(), TOL)}, {"x": 1.0, **_run(status), **verdicts(_run(status), TOL)}]
    assert bp.levels(rows, "holds_constraints") == [bp.Level(1.0, 1, 1)]


def test_the_first_crossing_is_the_earliest_group_and_nan_is_no_crossing():
    assert first_crossing(_run(att1=2.0, att2=1.5, p2=float("nan"))) == ("att2", 1.5)
    assert first_crossing(_run(p2=float("nan"))) is None


# --------------------------------------------------------------------------------------------
# Three breaking points of a constructed table

AXIS = {"name": "command latency", "key": "network.commands.latency", "unit": "ms", "to_si": 0.001,
        "values": [1, 2, 5, 10], "spacing": "log", "quantum": 1,
        "set": {"network.enabled": True, "network.command_link": "radio"}}
SPEC = {"name": "t", "base": "paper", "duration": 1.0, "settle_s": 0.5, "seeds": 3, "max_rounds": 4,
        "tracking_tol": TOL, "controller": [{"name": "AETM", "set": {"controller.trigger": "aetm"}}], "axis": [AXIS]}


def _table() -> list[dict]:
    """1 ms: all hold; 2 ms: the rate bound crossed at 1-2 s, tracking fine; 5 ms: attitude crossed
    too and 0.4 m error; 10 ms: diverged at 3-4 s (the regimes of the paper's controller)."""
    per_value = {
        1: [_run()] * 3,
        2: [_run(att2=1.0 + j / 2) for j in range(3)],
        5: [_run(max_err=0.4, att2=0.5, att1=0.9 + j / 10) for j in range(3)],
        10: [_run("diverged", max_err=None, fail_t=3.0 + j / 2, att2=0.3, att1=0.6) for j in range(3)],
    }
    rows = []
    for x, runs in per_value.items():
        for j, r in enumerate(runs):
            rows.append({"part": "command latency", "controller": "AETM", "axis": "command latency", "x": float(x),
                         "seed": j, "round": 0, **r, **verdicts(r, TOL)})
    return rows


def test_three_breaking_points_of_a_constructed_table():
    rows = _table()
    got = {v: bp.bracket(bp.levels(rows, v), 0.9) for v in VERDICTS}
    assert {v: (b.lo.value, b.hi.value) for v, b in got.items()} == {
        "holds_constraints": (1.0, 2.0), "holds_tracking": (2.0, 5.0), "holds_stability": (5.0, 10.0)}


def test_the_failure_modes_at_the_breaking_points():
    rows = _table()
    at = lambda x: [r for r in rows if r["x"] == x]
    assert failure_text(at(2.0), "holds_constraints") == "body rate crossed first in 3/3 at t = 1.00-2.00 s"
    assert failure_text(at(5.0), "holds_tracking") == "error after settling 400 mm (median of 3)"
    assert failure_text(at(10.0), "holds_stability") == "diverged 3/3 at t = 3.00-4.00 s"
    assert failure_text(at(1.0), "holds_constraints") == ""


def test_bisection_follows_each_verdict():
    """Round 1 tests, every seed, the middle of each open bracket: (1, 2) is one quantum (closed),
    (2, 5) -> sqrt(10) = 3.16 -> 3 ms, (5, 10) -> sqrt(50) = 7.07 -> 7 ms."""
    spec = parse_study(SPEC)
    cells = bisection_cells(spec, _table(), 1)
    assert sorted({c.values[0][1] for c in cells}) == [3.0, 7.0]
    assert len(cells) == 2 * spec.seeds and all(c.round == 1 for c in cells)


def test_below_and_beyond_the_range_are_results():
    spec = parse_study(SPEC)
    axis = spec.axes[0]
    rows = [r for r in _table() if r["x"] >= 2.0]
    below = bp.bracket(bp.levels(rows, "holds_constraints"), 0.9)
    assert format_breaking_point(axis, below, rows, "holds_constraints") == (
        "below the range (< 2 ms; 0/3 held there — body rate crossed first in 3/3 at t = 1.00-2.00 s)")
    fine = [r for r in _table() if r["x"] <= 2.0]
    beyond = bp.bracket(bp.levels(fine, "holds_stability"), 0.9)
    assert format_breaking_point(axis, beyond, fine, "holds_stability") == "beyond the range (≥ 2 ms; 3/3 held there)"


def test_the_report_table_has_one_row_per_axis_from_the_rows():
    spec = parse_study(SPEC)
    md = breaking_point_table(spec, _table(), "holds_stability")
    assert md[2] == "| command latency [ms] | 5 ms (3/3 held; fails at 10: 0/3 — diverged 3/3 at t = 3.00-4.00 s) |"


def test_two_sided_clopper_pearson_matches_the_closed_forms():
    # held = 0: the upper end solves (1 - p)^n = a/2; held = n: the lower end solves p^n = a/2
    for n in (1, 3, 10):
        assert bp.interval(0, n) == pytest.approx((0.0, 1 - 0.025 ** (1 / n)), rel=1e-9)
        assert bp.interval(n, n) == pytest.approx((0.025 ** (1 / n), 1.0), rel=1e-9)
    lo, hi = bp.interval(5, 10)
    assert lo == pytest.approx(0.187086, abs=1e-5) and hi == pytest.approx(0.812914, abs=1e-5)  # textbook values
    assert bp.interval(0, 0) == (0.0, 1.0)
