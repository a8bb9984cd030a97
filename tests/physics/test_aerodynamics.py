"""Rotor aerodynamics (downwash, ground effect, rotor drag) and quad-quad collisions."""

from __future__ import annotations

import numpy as np
import pytest

import quavmj
from quavmj.physics import aerodynamics as aero
from quavmj.physics.airframes import load_airframe

PAPER = load_airframe("paper")
HOVER_T = 1.4 * 9.8


def test_downwash_is_zero_side_by_side_and_grows_as_one_flies_above_the_other():
    R = PAPER.prop_radius
    assert aero.downwash(0.0, 0.5, HOVER_T, R, R) == 0.0  # side by side
    assert aero.downwash(-1.0, 0.0, HOVER_T, R, R) == 0.0  # the other one is below
    # at 1 m below, moving in under the upper one: the force grows monotonically
    beside = [aero.downwash(1.0, r, HOVER_T, R, R) for r in (0.7, 0.5, 0.25, 0.1, 0.0)]
    assert all(a < b for a, b in zip(beside, beside[1:])) and beside[0] > 0
    assert aero.downwash(1.0, 1.0, HOVER_T, R, R) == 0.0  # beyond four half-widths of the jet (0.18 m here)
    # directly below: decays with the vertical distance, and never exceeds the upper one's thrust
    below = [aero.downwash(dz, 0.0, HOVER_T, R, R) for dz in (0.5, 2.0, 4.0, 8.0)]
    assert all(a >= b for a, b in zip(below, below[1:])) and below[-1] < below[0]
    assert below[0] == pytest.approx(HOVER_T, rel=1e-12)  # all of the jet's momentum flux


def test_ground_effect_follows_cheeseman_bennett():
    R = PAPER.prop_radius
    f = 3.43
    assert aero.ground_effect(10.0, f, R) == pytest.approx(f * ((1 / (1 - (R / 40) ** 2)) - 1), rel=1e-12)
    assert aero.ground_effect(R, f, R) == pytest.approx(f * (1 / (1 - 1 / 16) - 1), rel=1e-12)
    assert aero.ground_effect(0.0, f, R) == pytest.approx(f / 3, rel=1e-12)  # clipped at R/2: 4/3


def test_rotor_drag_opposes_the_airspeed_in_the_rotor_plane():
    out = np.zeros(6)
    f = np.full(4, 3.43)
    aero.rotor_drag(np.eye(3)[None], np.array([[2.0, 0.0, 0.0]]), np.zeros((1, 3)), np.zeros((1, 3)), 0,
                    PAPER.positions, f[None], PAPER.k_f, PAPER.k_d, PAPER.k_z, out)
    w = np.sqrt(3.43 / PAPER.k_f)
    assert out[0] == pytest.approx(-4 * w * PAPER.k_d * 2.0, rel=1e-12) and out[1] == out[2] == 0.0
    np.testing.assert_allclose(out[3:], 0.0, atol=1e-15)  # symmetric rotors: no moment
    # a wind equal to the velocity: no airspeed, no drag
    aero.rotor_drag(np.eye(3)[None], np.array([[2.0, 0.0, 0.0]]), np.zeros((1, 3)), np.array([[2.0, 0.0, 0.0]]), 0,
                    PAPER.positions, f[None], PAPER.k_f, PAPER.k_d, PAPER.k_z, out)
    np.testing.assert_allclose(out, 0.0, atol=1e-15)


def _stacked(**extra):
    """Two quads, one 0.6 m above the other and 0.1 m beside it, two far away (hover leader)."""
    table = {"duration": 1.0, "disturbance": [], "airframe.model": "rotors", "graph.kind": "chain",
             "agents.offsets": [[0, 0, 0], [0.1, 0, 0.6], [3, 0, 0], [-3, 0, 0]]}
    table["agents.init_pos"] = [[o[0], o[1], o[2] + 1.0] for o in table["agents.offsets"]]
    table.update(extra)
    return quavmj.load_scenario("hover", table)


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_downwash_in_a_run_pushes_only_the_lower_quad():
    on = quavmj.run(_stacked(**{"aerodynamics.downwash": True}), controller=None)
    off = quavmj.run(_stacked(), controller=None)
    assert on.status == off.status == "ok"
    d = on.series["dist_true_p"][10:, :, 2]  # m/s^2, after the first step (the rotors have run)
    assert np.all(d[:, 0] < -1.0)  # the lower one: pushed down by more than 1 m/s^2
    np.testing.assert_array_equal(d[:, 1], 0.0)  # the upper one: nothing (nobody above it)
    assert np.abs(d[:, 2:]).max() < 1e-9  # 3 m beside the upper one: only the jet's Gaussian tail
    np.testing.assert_array_equal(off.series["dist_true_p"], 0.0)


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_two_agents_flown_into_each_other_make_a_contact_event():
    sc = quavmj.load_scenario("hover", {
        "duration": 1.5, "disturbance": [], "airframe.model": "rotors", "graph.kind": "chain",
        "agents.offsets": [[0, 0, 0], [0.3, 0, 0], [3, 0, 0], [-3, 0, 0]],
        "agents.init_pos": [[-0.6, 0, 1], [0.9, 0, 1], [3, 0, 1], [-3, 0, 1]], "controller": {"kind": "se3"},
        "output.log_every": 1})
    run = quavmj.run(sc)
    c = run.summary["collisions"]
    assert c["count"] >= 1 and c["events"][0]["agents"] == [0, 1] and c["events"][0]["relative_speed"] > 0
    assert c["min_distance_m"] < 2 * load_airframe("paper").collision_radius
    k = int(round(c["events"][0]["t"] / 0.001))
    assert run.series["contact"][k, :2].tolist() == [1.0, 1.0] and run.series["contact"][k, 2:].sum() == 0
    assert run.series["contact"][0].sum() == 0
    far = quavmj.run(sc, overrides={"agents.offsets": [[0, 0, 0], [1.5, 0, 0], [3, 0, 0], [-3, 0, 0]],
                                    "agents.init_pos": [[0, 0, 1], [1.5, 0, 1], [3, 0, 1], [-3, 0, 1]]})
    assert far.summary["collisions"]["count"] == 0
    assert far.summary["collisions"]["min_distance_m"] == pytest.approx(1.5, abs=0.05)


@pytest.mark.compile_group("paper-loop-then-python-hosted", 0)
def test_ideal_runs_have_no_collisions_unless_asked():
    run = quavmj.run("paper", overrides={"duration": 0.2})
    assert "collisions" not in run.summary and "rotor_cmd" not in run.series
