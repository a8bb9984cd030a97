"""The summary's derived numbers by hand (issue 39): event-trigger metrics from known flags, a sweep
row from a known summary, the divergence envelope at its edges. Quick: no run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quavmj.simulation.buffers import Envelope
from quavmj.simulation.envelope import NONFINITE, OK, OUTSIDE, check_envelope
from quavmj.simulation.trigger_metrics import _loop_events
from quavmj.studies.sweep.metrics import flatten_summary


def test_inter_event_times_and_the_longest_gap_by_hand():
    h, k_end = 1e-3, 100
    flags = np.zeros(k_end, bool)
    flags[[3, 10, 12, 40]] = True  # gaps 7, 2, 28 steps; from 0 to 3, and from 40 to the end (60)
    ev = _loop_events(flags, sent=4, calls=50, h=h, k_end=k_end)
    iet = np.array([7, 2, 28]) * h
    assert ev["iet_mean_s"] == pytest.approx(iet.mean(), rel=1e-12), ev
    assert ev["iet_min_s"] == pytest.approx(0.002, rel=1e-12)
    assert ev["iet_p5_s"] == pytest.approx(np.percentile(iet, 5), rel=1e-12)
    assert ev["longest_gap_s"] == pytest.approx(0.060, rel=1e-12), f"longest gap {ev['longest_gap_s']}, by hand 0.060 s"
    assert ev["rate_vs_time_driven"] == pytest.approx(4 / 50)
    assert (ev["transmissions"], ev["delivered"], ev["dropped"]) == (4, 4, 0)
    one = _loop_events(np.eye(1, 20, 5, dtype=bool)[0], sent=1, calls=20, h=h, k_end=20)
    assert one["iet_mean_s"] is None and one["longest_gap_s"] == pytest.approx(0.015)  # 5 -> 20


def _summary():
    agents = []
    for i in range(3):
        agents.append({"agent": i, "rms_track_err": 0.1 * (i + 1), "max_track_err": [0.5, 0.9, 0.7][i],
                       "triggers_p": 10 * (i + 1), "triggers_att": 100, "saturated_steps": i, "steps": 200,
                       "min_margin": {"p1": 0.3 - 0.1 * i, "p2": 1.0, "att1": 0.2, "att2": [2.0, -0.5, 1.0][i]},
                       "first_violation_s": {"p1": None, "p2": None, "att1": None, "att2": [None, 1.5, None][i]}})
    return {"constraints_held": False, "saturated": True, "sim_s": 0.2, "wall_s": 1.0, "agents": agents}


def test_a_sweep_row_from_a_summary_by_hand():
    row = flatten_summary(_summary(), 3)
    assert row["rate_p.agent1"] == pytest.approx(20 / 200) and row["rate_att.agent2"] == pytest.approx(0.5)
    assert row["rate_p.mean"] == pytest.approx((10 + 20 + 30) / 200 / 3), f"rate_p.mean {row['rate_p.mean']}"
    assert row["rms_track_err.max"] == pytest.approx(0.3) and row["max_track_err.max"] == 0.9
    assert row["min_margin.att2.min"] == -0.5 and row["min_margin.p1.min"] == pytest.approx(0.1)
    assert row["first_violation_s.att2.agent1"] == 1.5 and row["first_violation_s.att2.agent0"] is None
    assert row["constraints_held"] is False and row["saturated_steps.agent2"] == 2


ENV = Envelope(max_distance=5.0, max_speed=10.0, max_tilt=1.0, max_rate=20.0)


def _check(**change):
    n = 2
    state = {"pos": np.zeros((n, 3)), "vel": np.zeros((n, 3)), "euler": np.zeros((n, 3)), "omega": np.zeros((n, 3))}
    for key, (i, a, value) in change.items():
        state[key][i, a] = value
    offsets = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    return check_envelope(state["pos"], state["vel"], state["euler"], state["omega"], np.zeros(3), offsets, ENV)


def test_the_envelope_names_the_agent_and_quantity_just_past_each_limit():
    assert _check() == (OK, -1, -1)
    # agent 1's reference is at x = -1: 5.9 m from it is past 5 m, 3.9 m is within
    assert _check(pos=(1, 0, 4.9)) == (OUTSIDE, 1, 0), "5.9 m from its reference"
    assert _check(pos=(1, 0, -5.9)) == (OK, -1, -1), "4.9 m from its reference"
    assert _check(vel=(0, 2, -10.01)) == (OUTSIDE, 0, 1)
    assert _check(vel=(0, 2, 9.99)) == (OK, -1, -1)
    assert _check(euler=(1, 1, 1.01)) == (OUTSIDE, 1, 2), "pitch past max_tilt"
    assert _check(euler=(1, 2, 3.0)) == (OK, -1, -1), "yaw is not a tilt"
    assert _check(omega=(0, 2, 20.5)) == (OUTSIDE, 0, 3)
    assert _check(vel=(1, 1, math.nan)) == (NONFINITE, 1, 1)
    assert _check(omega=(0, 0, math.inf)) == (NONFINITE, 0, 3)
