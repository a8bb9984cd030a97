"""Parameter validation and bad input: clear ValueErrors naming field, agent, group, axis."""

import math

import numpy as np
import pytest

from quavmj.controllers.formation import FormationController
from quavmj.controllers.interface import Controller, Observation
from quavmj.controllers.params import (
    PAPER_OFFSETS,
    AttitudeGains,
    FilterParams,
    FormationParams,
    GuardParams,
    ObserverParams,
    PositionGains,
    TriggerParams,
)
from quavmj.controllers.records import pack


def _obs(pos=None, **kw):
    base = dict(pos=np.array(PAPER_OFFSETS) if pos is None else pos, vel=np.zeros((4, 3)),
                euler=np.zeros((4, 3)), omega=np.zeros((4, 3)), leader_pos=np.array([0.0, 0.5, 0.0]),
                leader_vel=np.array([np.pi / 16, 0.0, 0.1]))
    base.update(kw)
    return Observation(**base)


def test_defaults_are_spec_table_and_broadcast_per_agent_and_axis():
    p = FormationParams(position=PositionGains(k1=[2, 2, 3, 2], k2=[[5, 5, 5]] * 3 + [[5, 5, 6]]))
    kp = pack(p)
    assert kp.n == 4 and kp.h == 0.001 and kp.g == 9.8
    np.testing.assert_array_equal(kp.position.k1[:, 0], [2, 2, 3, 2])
    assert kp.position.k2[3, 2] == 6 and kp.attitude.k3[0, 0] == 10 and kp.attitude.k4[0, 0] == 15
    np.testing.assert_allclose(kp.observer_p.gamma[0], [1, 3, 1.5])
    np.testing.assert_allclose(kp.observer_p.ts, math.log(80) / (2 * math.log(3)))
    np.testing.assert_array_equal(kp.graph.gamma_deg, [1, 1, 1, 2])
    np.testing.assert_allclose(kp.extraction.tilt_max, 0.9 * math.pi / 6)
    np.testing.assert_allclose(kp.extraction.u3_min, 0.2 * 9.8)
    assert (kp.position.eta[0, 0], kp.attitude.eta1[0, 0], kp.attitude.eta2[0, 0]) == (0.02, 0.02, 0.01)
    assert kp.observer_att.hinv == 1 and kp.observer_p.hinv == 0 and kp.sign == -1.0
    assert kp.trigger_p.mode == 0
    assert isinstance(FormationController(p), Controller)


@pytest.mark.parametrize("params, match", [
    (FormationParams(position=PositionGains(k1=[2, 2, -1, 2])), r"position\.k1.*agent 2.*> 0"),
    (FormationParams(attitude=AttitudeGains(k4=[[15, 15, 15]] * 3 + [[15, math.nan, 15]])),
     r"attitude\.k4.*agent 3, axis 1.*finite"),
    (FormationParams(position=PositionGains(k2=[1.0, 2.0])), r"position\.k2: shape \(2,\)"),
    (FormationParams(trigger_att=TriggerParams(chi=0.0)), r"trigger_att\.chi.*agent 0.*> 0"),
    (FormationParams(trigger_p=TriggerParams(mode="sometimes")), r"trigger_p\.mode"),
    (FormationParams(filters=FilterParams(eta_att2=[0.01, 0.01, 0.0001, 0.01])),
     r"filters\.eta_att2.*agent 2"),
    (FormationParams(mass=[1.4, 1.4, 0.0, 1.4]), r"mass.*agent 2"),
    (FormationParams(inertia=(0.02, -0.02, 0.03)), r"inertia.*axis 1"),
    (FormationParams(attitude=AttitudeGains(delta_c=1.0)), r"attitude\.delta_c.*> 1"),
    (FormationParams(observer_att=ObserverParams(eps0=[80, 80, 0.5, 80])), r"observer_att\.eps0.*agent 2"),
    (FormationParams(observer_p=ObserverParams(innovation="hinv")), r"observer_p\.innovation"),
    (FormationParams(guards=GuardParams(barrier_clip=1.0)), r"guards\.barrier_clip"),
    (FormationParams(offsets=[[0, 0, 0]]), r"graph: has 4 agents"),
    (FormationParams(dt=0.0), r"dt"),
])
def test_bad_parameters_raise_before_running(params, match):
    with pytest.raises(ValueError, match=match):
        FormationController(params)


#: The bounds of (36), (44), (45) and (57), (65), (66), written out: the gains, TBLF weights and ρ
#: > 0, the leakage δ_k and χ̄ ≥ 0, the adaptive law's δ_c, δ_d > 1; (accepted, refused) values.
_LOOP_BOUNDS = {"k": (1e-9, 0.0), "beta": (1e-9, 0.0), "rho": (1e-9, 0.0), "delta_k": (0.0, -1e-9),
                "chibar": (0.0, -1e-9), "delta_c": (1.0 + 1e-9, 1.0), "delta_d": (1.0 + 1e-9, 1.0)}


@pytest.mark.parametrize("loop, table", [("position", PositionGains), ("attitude", AttitudeGains)])
def test_each_loop_gain_is_held_to_its_bound(loop, table):
    """Both loops' tables are one type: every field, set alone on agent 1, passes at its bound's
    edge and fails just past it with the field's scenario key and the agent named."""
    import dataclasses

    for f in dataclasses.fields(table):
        role = f.name.rstrip("0123456789") if f.name[0] in "kb" else f.name
        ok, bad = _LOOP_BOUNDS[role]
        base = getattr(table(), f.name)
        pack(FormationParams(**{loop: table(**{f.name: [base, ok, base, base]})}))
        with pytest.raises(ValueError, match=rf"^{loop}\.{f.name}: value .* for agent 1, axis 0 must be"):
            pack(FormationParams(**{loop: table(**{f.name: [base, bad, base, base]})}))
    assert [f.name for f in dataclasses.fields(table)][:4] == (
        ["k1", "k2", "beta1", "beta2"] if loop == "position" else ["k3", "k4", "beta3", "beta4"])


def test_a_loop_given_the_other_loops_table_is_refused():
    with pytest.raises(ValueError, match=r"^position: expected PositionGains, got AttitudeGains"):
        pack(FormationParams(position=AttitudeGains()))


def test_bad_observations_raise_in_reset():
    c = FormationController()
    with pytest.raises(ValueError, match=r"observation\.vel: shape"):
        c.reset(0.0, _obs(vel=np.zeros((3, 3))))
    with pytest.raises(ValueError, match=r"observation\.omega: non-finite"):
        c.reset(0.0, _obs(omega=np.full((4, 3), np.inf)))


def test_initial_state_outside_constraints_names_agent_group_axis():
    c = FormationController()
    pos = np.array(PAPER_OFFSETS)
    pos[2, 2] += 3.0  # |z − z^d| < 2 violated
    with pytest.raises(ValueError, match=r"group p1 for agent 2, axis z"):
        c.reset(0.0, _obs(pos=pos))
    vel = np.zeros((4, 3))
    vel[1, 0] = 4.5
    with pytest.raises(ValueError, match=r"group p2 for agent 1, axis vx"):
        c.reset(0.0, _obs(vel=vel))
    euler = np.zeros((4, 3))
    euler[3, 0] = 0.6
    with pytest.raises(ValueError, match=r"group att1 for agent 3, axis roll"):
        c.reset(0.0, _obs(euler=euler))
    omega = np.zeros((4, 3))
    omega[0, 2] = -14.5
    with pytest.raises(ValueError, match=r"group att2 for agent 0, axis r"):
        c.reset(0.0, _obs(omega=omega))


def test_desired_attitude_outside_bounds_without_tilt_clamp():
    # controllers/README.md §10 (G1): without G1, Q1's initial demand is a 45° tilt > π/6.
    c = FormationController(FormationParams(guards=GuardParams(tilt_clamp=False)))
    with pytest.raises(ValueError, match=r"Σ_d\(0\) outside constraint group att1 for agent 0, axis"):
        c.reset(0.0, _obs())
    FormationController().reset(0.0, _obs())  # with G1 it is admissible
