"""Disturbances and wind: values, the protocol's consistency, seeding, composition, validation."""

from __future__ import annotations

import numpy as np
import pytest

from quavmj.physics.disturbances import (
    CustomDisturbance,
    DisturbanceSum,
    NoDisturbance,
    PaperSinusoids,
    Sinusoids,
    StrongDisturbance,
)
from quavmj.physics.state import PlantState
from quavmj.physics.wind import ConstantWind, DragModel, DrydenWind, drag_kernel

T = np.array([0.0, 0.37, 1.0, 12.5, 39.999])


def _state(n, vel=None):
    s = PlantState.empty(n)
    if vel is not None:
        s.vel[:] = vel
    return s


def _protocol_holds(d, t, state):
    """d(t, state) == time_series(t) + drag(v - wind(t)) + python-only part, for each t."""
    D1s, D2s = d.time_series(t)
    winds = d.wind_velocity(t)
    for k, tk in enumerate(t):
        D1, D2 = d(tk, state)
        e1 = D1s[k].copy()
        if d.drag is not None:
            e1 += d.drag.accel(state.vel, winds[k])
        np.testing.assert_allclose(D1, e1, rtol=0, atol=1e-14)
        np.testing.assert_allclose(D2, D2s[k], rtol=0, atol=1e-14)


def test_paper_sinusoids_follow_the_spec_table():
    d = PaperSinusoids.paper()
    D1, D2 = d.time_series(T)
    assert D1.shape == D2.shape == (5, 4, 3)
    # QUAV 1 (agent 0): a1 = (0.3, 1.2, 1.3), w1 = (0.4, 0.3, 0.5); a2 = (1.1, 1.2, 1.2), w2 = (0.5, 0.1, 0.4)
    t = T[3]
    np.testing.assert_allclose(D1[3, 0], [0.3 * np.sin(0.4 * t), 1.2 * np.sin(0.3 * t), 1.3 * np.sin(0.5 * t)])
    np.testing.assert_allclose(D2[3, 0], [1.1 * np.cos(0.5 * t), 1.2 * np.cos(0.1 * t), 1.2 * np.cos(0.4 * t)])
    # QUAV 4 (agent 3): a2 = (1.4, 1.2, 1.3), w2 = (0.5, 0.2, 0.1)
    np.testing.assert_allclose(D2[3, 3], [1.4 * np.cos(0.5 * t), 1.2 * np.cos(0.2 * t), 1.3 * np.cos(0.1 * t)])
    np.testing.assert_allclose(D1[0], 0.0)  # sin at t = 0
    np.testing.assert_allclose(D2[0], d.a2)  # cos at t = 0
    assert not d.python_only and d.drag is None
    _protocol_holds(d, T, _state(4))


def test_general_sinusoids_with_phases_reduce_to_the_paper_form():
    p = PaperSinusoids.paper()
    same = Sinusoids(p.a1, p.w1, p.a2, p.w2)
    for a, b in zip(same.time_series(T), p.time_series(T)):
        np.testing.assert_array_equal(a, b)
    d = Sinusoids([1.0, 2.0, 0.5], [0.3, 0.0, 1.0], [0.2, 0.1, 0.4], [0.5, 0.5, 0.0], n=3,
                  ph1=[0.1, np.pi / 2, 0.0], ph2=0.3)
    D1, D2 = d.time_series(T)
    assert D1.shape == (5, 3, 3)
    t = T[2]
    np.testing.assert_allclose(D1[2, 1], [np.sin(0.3 * t + 0.1), 2.0, 0.5 * np.sin(t)], atol=1e-15)
    np.testing.assert_allclose(D2[2, 0], [0.2 * np.cos(0.5 * t + 0.3), 0.1 * np.cos(0.5 * t + 0.3), 0.4 * np.cos(0.3)],
                               atol=1e-15)
    with pytest.raises(ValueError, match=r"Sinusoids.ph1\[1\]: must be finite"):
        Sinusoids(np.ones((2, 3)), np.ones((2, 3)), np.ones((2, 3)), np.ones((2, 3)), ph1=[[0, 0, 0], [0, np.nan, 0]])


def test_strong_disturbance_parts_and_amplitude():
    t = T[3]
    D1, D2 = StrongDisturbance(3).time_series(T)
    np.testing.assert_allclose(D1[3], np.tile(100 * np.sin(np.array([0.2, 0.3, 0.05]) * t), (3, 1)))
    np.testing.assert_allclose(D2[3], np.tile(100 * np.sin(np.array([0.5, 0.1, 0.4]) * t), (3, 1)))
    D1, D2 = StrongDisturbance(4, attitude=False, amplitude=50).time_series(T)
    assert np.abs(D1).max() > 10 and np.abs(D1).max() <= 50 and not D2.any()
    D1, D2 = StrongDisturbance(4, position=False).time_series(T)
    assert not D1.any() and np.abs(D2).max() > 10


def test_sum_adds_terms_and_composes_with_plus():
    a, b = PaperSinusoids.paper(), StrongDisturbance(4, amplitude=2.0)
    s = a + b + NoDisturbance(4)
    assert isinstance(s, DisturbanceSum) and len(s.terms) == 3
    (A1, A2), (B1, B2), (S1, S2) = a.time_series(T), b.time_series(T), s.time_series(T)
    np.testing.assert_allclose(S1, A1 + B1, atol=1e-15)
    np.testing.assert_allclose(S2, A2 + B2, atol=1e-15)
    _protocol_holds(s, T, _state(4))


def test_constant_wind_drag_on_relative_airspeed():
    drag = DragModel.default(2, mass=[1.4, 2.0])
    d = ConstantWind([5.0, 0.0, 0.0], drag)
    state = _state(2, vel=[[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    D1, D2 = d(3.0, state)
    # Agent 0 at rest in a 5 m/s wind: pushed downwind by (c1 * 5 + c2 * 25) / m; agent 1 moves with it.
    np.testing.assert_allclose(D1[0], [(0.25 * 5 + 0.03 * 25) / 1.4, 0, 0], rtol=1e-14)
    np.testing.assert_allclose(D1[1], 0.0, atol=1e-15)
    assert not D2.any()
    # |v_rel| is the norm of the 3-vector, coefficients per axis.
    state = _state(2, vel=[[0.0, 3.0, -4.0], [0.0, 0.0, 0.0]])
    v_rel = np.array([-5.0, 3.0, -4.0])
    expected = -(np.array(drag.c1[0]) * v_rel + np.array(drag.c2[0]) * np.linalg.norm(v_rel) * v_rel) / 1.4
    np.testing.assert_allclose(d(0.0, state)[0][0], expected, rtol=1e-14)
    np.testing.assert_array_equal(d.time_series(T)[0], 0.0)  # wind is not state-free acceleration
    np.testing.assert_array_equal(d.wind_velocity(T)[:, 1], np.tile([5.0, 0, 0], (5, 1)))
    _protocol_holds(d, T, state)


def test_drag_kernel_equals_drag_model():
    rng = np.random.default_rng(0)
    drag = DragModel(rng.uniform(0, 1, (5, 3)), rng.uniform(0, 0.1, (5, 3)), rng.uniform(1, 2, 5))
    vel, wind = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    D1 = np.ones((5, 3))
    drag_kernel(vel, wind, drag.c1, drag.c2, drag.mass, D1)
    np.testing.assert_allclose(D1, 1.0 + drag.accel(vel, wind), rtol=0, atol=1e-15)


def test_dryden_gusts_are_seeded_and_independent_of_the_time_grid():
    t = np.arange(0, 25.0, 0.001)  # crosses two internal blocks of 1024 x 10 ms
    a = DrydenWind(seed=7, n=3).wind_velocity(t)
    b = DrydenWind(seed=7, n=3)
    chunks = np.concatenate([b.wind_velocity(t[i : i + 1000]) for i in range(0, t.size, 1000)])
    np.testing.assert_array_equal(a, chunks)  # chunked == whole
    c = DrydenWind(seed=7, n=3)
    np.testing.assert_array_equal(c.wind_velocity(t[::-1][:5000]), a[::-1][:5000])  # any order
    assert np.abs(a - DrydenWind(seed=8, n=3).wind_velocity(t)).max() > 0.1  # seed matters
    assert np.abs(a[:, 0] - a[:, 1]).max() > 0.1  # agents see independent gusts ...
    s = DrydenWind(seed=7, n=3, shared=True).wind_velocity(t)
    np.testing.assert_array_equal(s[:, 0], s[:, 2])  # ... unless shared


def test_dryden_statistics_match_sigma_and_correlation_time():
    sigma, L, V = np.array([1.5, 1.0, 0.5]), np.array([2.0, 2.0, 1.0]), 4.0  # tau = 0.5, 0.5, 0.25 s
    d = DrydenWind(mean=[3.0, 0.0, 0.0], sigma=sigma, length_scale=L, airspeed=V, seed=1, n=8)
    t = np.arange(0, 400.0, 0.01)
    g = d.wind_velocity(t) - [3.0, 0.0, 0.0]
    std = g.std(axis=(0, 1))  # 8 agents x 400 s = 6400 correlation times of the slowest axis
    np.testing.assert_allclose(std, sigma, rtol=0.05)
    lag = int(round(0.5 / 0.01))  # autocorrelation at tau_x = L/V is 1/e
    r = (g[lag:, :, 0] * g[:-lag, :, 0]).mean() / g[:, :, 0].var()
    assert abs(r - np.exp(-1)) < 0.05
    assert abs(d.wind_velocity(t)[:, :, 0].mean() - 3.0) < 0.1


def test_custom_disturbance_is_python_only_and_checked():
    def push(t, state):
        return np.full((state.n, 3), t), -state.omega

    d = CustomDisturbance(push)
    state = _state(2)
    state.omega[:] = [[1, 2, 3], [4, 5, 6]]
    D1, D2 = d(0.5, state)
    np.testing.assert_array_equal(D1, 0.5)
    np.testing.assert_array_equal(D2, -state.omega)
    assert d.python_only
    s = PaperSinusoids(np.ones((2, 3)), np.ones((2, 3)), np.zeros((2, 3)), np.zeros((2, 3))) + d
    assert s.python_only
    D1s, _ = s(0.5, state)
    np.testing.assert_allclose(D1s, 0.5 + np.sin(0.5), atol=1e-15)
    np.testing.assert_array_equal(s.time_series([0.5])[0][0], np.sin(0.5))  # state-free part only

    with pytest.raises(ValueError, match=r"CustomDisturbance\(bad\): D1 must have shape \(2, 3\), got \(3,\) at t=0.25"):
        CustomDisturbance(lambda t, s: (np.zeros(3), np.zeros((2, 3))), name="bad")(0.25, state)
    with pytest.raises(ValueError, match=r"CustomDisturbance\(nan\): D2\[1\] is not finite at t=1.5"):
        CustomDisturbance(lambda t, s: (np.zeros((2, 3)), np.array([[0, 0, 0], [np.nan, 0, 0]])), name="nan")(1.5, state)
    with pytest.raises(ValueError, match=r"must return a pair"):
        CustomDisturbance(lambda t, s: np.zeros((2, 3)))(0.0, state)
    with pytest.raises(ValueError, match=r"CustomDisturbance.fn: must be callable"):
        CustomDisturbance(3.0)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: PaperSinusoids(np.ones((4, 3)), np.ones((3, 3)), np.ones((4, 3)), np.ones((4, 3))),
         r"PaperSinusoids.w1: expected shape \(4, 3\), got \(3, 3\)"),
        (lambda: PaperSinusoids(np.ones(3), np.ones(3), np.ones(3), np.ones(3)), r"PaperSinusoids.a1: expected shape"),
        (lambda: PaperSinusoids(np.ones((2, 3)), [[1, 1, 1], [1, -0.1, 1]], np.ones((2, 3)), np.ones((2, 3))),
         r"PaperSinusoids.w1\[1\]: must be >= 0"),
        (lambda: PaperSinusoids(np.ones((2, 3)), np.ones((2, 3)), [[1, np.nan, 1], [1, 1, 1]], np.ones((2, 3))),
         r"PaperSinusoids.a2\[0\]: must be finite"),
        (lambda: StrongDisturbance(0), r"StrongDisturbance.n"),
        (lambda: StrongDisturbance(4, amplitude=np.inf), r"StrongDisturbance.amplitude"),
        (lambda: ConstantWind([1.0, 0.0, 0.0]), r"ConstantWind: give n"),
        (lambda: ConstantWind(np.ones((3, 3)), DragModel.default(2)), r"ConstantWind.drag: built for 2 agents"),
        (lambda: ConstantWind([1.0, np.inf, 0.0], n=2), r"ConstantWind.velocity\[0\]: must be finite"),
        (lambda: DragModel(np.ones((2, 3)), [[0, 0, 0], [0, -1, 0]], 1.4), r"DragModel.c2\[1\]: must be >= 0"),
        (lambda: DragModel(np.ones((2, 3)), np.ones((2, 3)), [1.4, 0.0]), r"DragModel.mass\[1\]: must be > 0"),
        (lambda: DrydenWind(n=2, sigma=[1, -1, 1]), r"DrydenWind.sigma\[0\]: must be >= 0"),
        (lambda: DrydenWind(n=2, length_scale=[1, 0, 1]), r"DrydenWind.length_scale\[0\]: must be > 0"),
        (lambda: DrydenWind(n=2, airspeed=0.0), r"DrydenWind.airspeed: must be > 0"),
        (lambda: DrydenWind(n=2, seed=-1), r"DrydenWind.seed"),
        (lambda: PaperSinusoids.paper() + StrongDisturbance(3), r"different numbers of agents \[3, 4\]"),
        (lambda: ConstantWind([1, 0, 0], n=2) + DrydenWind(n=2, drag=DragModel(np.ones((2, 3)), np.ones((2, 3)), 1.4)),
         r"different drag models"),
    ],
)
def test_bad_parameters_raise_naming_field_and_agent(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_bad_times_and_agent_counts_raise():
    d = PaperSinusoids.paper()
    with pytest.raises(ValueError, match=r"t must have shape \(K,\)"):
        d.time_series(np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"time must be finite"):
        d.time_series([0.0, np.nan])
    with pytest.raises(ValueError, match=r"built for 4 agents, the state has 2"):
        d(0.0, _state(2))
    with pytest.raises(ValueError, match=r"DrydenWind: time must be >= 0"):
        DrydenWind(n=1).wind_velocity([-0.1])


def test_same_drag_model_may_be_shared_by_several_wind_terms():
    drag = DragModel.default(2)
    s = ConstantWind([2.0, 0, 0], drag) + DrydenWind(seed=0, drag=drag)
    assert s.drag is drag
    np.testing.assert_allclose(s.wind_velocity(T), 2.0 * np.array([1, 0, 0]) + s.terms[1].wind_velocity(T))
    _protocol_holds(s, T, _state(2, vel=[[1.0, 2.0, 0.0], [0.0, 0.0, -1.0]]))
