"""Physics kernels against independent expectations (issue 39): values, not shapes.

Each test compares a kernel with a hand computation, a second implementation written here from
the module's docstring, or a standard library's (scipy.signal) form of the same model, on
asymmetric inputs where a wrong sign or a swapped index changes the answer. All quick: no run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from quavmj.controllers.graph import LeaderGraph
from quavmj.physics import rotors as R
from quavmj.physics.aerodynamics import AIR_DENSITY, downwash, ground_effect, rotor_drag
from quavmj.physics.wind import DrydenWind

# --------------------------------------------------------------------------------------------
# The leader graph's constructors: the parents, by hand


def _parents(g: LeaderGraph) -> dict[int, list[int]]:
    a, _ = g.arrays()
    return {i: [int(j) for j in np.flatnonzero(a[i])] for i in range(g.n)}


@pytest.mark.parametrize("n, branching, parents", [
    (7, 2, {0: [], 1: [0], 2: [0], 3: [1], 4: [1], 5: [2], 6: [2]}),
    (7, 3, {0: [], 1: [0], 2: [0], 3: [0], 4: [1], 5: [1], 6: [1]}),
    (5, 1, {0: [], 1: [0], 2: [1], 3: [2], 4: [3]}),
])
def test_tree_gives_each_agent_the_parent_of_a_heap(n, branching, parents):
    g = LeaderGraph.tree(n, branching)
    got = _parents(g)
    wrong = {i: (got[i], p) for i, p in parents.items() if got[i] != p}
    assert not wrong, f"tree({n}, {branching}): agent: (parents, expected) {wrong}"
    assert list(g.arrays()[1]) == [1.0] + [0.0] * (n - 1), "the leader pins agent 0 only"
    assert list(g.gamma) == [1.0] * n  # one parent each (or the leader)


def test_chain_and_paper_graph_parents_by_hand():
    assert _parents(LeaderGraph.chain(4)) == {0: [], 1: [0], 2: [1], 3: [2]}
    assert _parents(LeaderGraph.paper()) == {0: [], 1: [0], 2: [0], 3: [1, 2]}
    indptr, indices, weights = LeaderGraph.paper().csr()
    assert indptr.tolist() == [0, 0, 1, 2, 4] and indices.tolist() == [0, 0, 1, 2] and weights.tolist() == [1.0] * 4


# --------------------------------------------------------------------------------------------
# Rotor drag: by hand, and a second implementation of the docstring's formula

POSITIONS = np.array([[0.1, 0.1, 0.02], [-0.1, 0.1, 0.02], [-0.1, -0.1, 0.02], [0.1, -0.1, 0.02]])
K_F, K_D, K_Z = 1e-5, 2e-4, 1e-4


def _drag(R_, vel, omega, wind, thrusts, i=0):
    out = np.zeros(6)
    rotor_drag(R_, vel, omega, wind, i, POSITIONS, thrusts, K_F, K_D, K_Z, out)
    return out


def test_rotor_drag_moments_by_hand_when_the_front_rotors_spin_faster():
    # level, climbing at 1 m/s: each hub meets (0, 0, 1) m/s; w = 400, 100, 100, 400 rad/s
    thrusts = np.array([[K_F * 400**2, K_F * 100**2, K_F * 100**2, K_F * 400**2]])
    out = _drag(np.eye(3)[None], np.array([[0.0, 0.0, 1.0]]), np.zeros((1, 3)), np.zeros((1, 3)), thrusts)
    # fz_r = -w_r k_z = -0.04, -0.01, -0.01, -0.04 N; M_y = -sum(x_r fz_r) = 0.006 N m; M_x = sum(y_r fz_r) = 0
    want = np.array([0.0, 0.0, -0.1, 0.0, 0.006, 0.0])
    assert np.allclose(out, want, rtol=0, atol=1e-15), f"(F, M) = {out.tolist()}, by hand {want.tolist()}"
    # the left rotors faster instead: a roll moment, no pitch
    thrusts = np.array([[K_F * 400**2, K_F * 400**2, K_F * 100**2, K_F * 100**2]])
    out = _drag(np.eye(3)[None], np.array([[0.0, 0.0, 1.0]]), np.zeros((1, 3)), np.zeros((1, 3)), thrusts)
    want = np.array([0.0, 0.0, -0.1, -0.006, 0.0, 0.0])
    assert np.allclose(out, want, rtol=0, atol=1e-15), f"(F, M) = {out.tolist()}, by hand {want.tolist()}"


def _rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def _drag_reference(R_, vel, omega, wind, thrusts):
    """The module docstring's formula, vectorised over the rotors (numpy)."""
    v_hub = R_.T @ (vel - wind) + np.cross(omega, POSITIONS)  # (4,3)
    w = np.sqrt(np.maximum(thrusts, 0.0) / K_F)
    F = -w[:, None] * np.array([K_D, K_D, K_Z]) * v_hub
    return np.concatenate([F.sum(axis=0), np.cross(POSITIONS, F).sum(axis=0)])


def test_rotor_drag_equals_the_docstrings_formula_on_an_asymmetric_state():
    rng = np.random.default_rng(3)
    for case in range(5):
        n = 3
        Rs = np.stack([_rot(rng.normal(size=3), rng.uniform(0.1, 1.0)) for _ in range(n)])
        vel, omega, wind = rng.normal(size=(n, 3)) * 3, rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
        thrusts = rng.uniform(0.5, 8.0, size=(n, 4))
        for i in range(n):
            got = _drag(Rs, vel, omega, wind, thrusts, i)
            want = _drag_reference(Rs[i], vel[i], omega[i], wind[i], thrusts[i])
            assert np.allclose(got, want, rtol=1e-12, atol=1e-15), (
                f"case {case} agent {i}: (F, M) = {got.tolist()}, formula {want.tolist()}")


def test_rotor_drag_of_each_agent_follows_its_own_row_when_agents_are_permuted():
    rng = np.random.default_rng(5)
    n = 4
    Rs = np.stack([_rot(rng.normal(size=3), rng.uniform(0.1, 1.0)) for _ in range(n)])
    vel, omega, wind = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    thrusts = rng.uniform(0.5, 8.0, size=(n, 4))
    perm = np.array([2, 0, 3, 1])
    for i in range(n):  # agent i of the permuted arrays is agent perm[i] of the originals
        a = _drag(Rs[perm], vel[perm], omega[perm], wind[perm], thrusts[perm], i)
        b = _drag(Rs, vel, omega, wind, thrusts, int(perm[i]))
        assert np.array_equal(a, b), f"agent {i} (was {perm[i]}): {a.tolist()} != {b.tolist()}"


def test_ground_effect_and_downwash_by_hand():
    # Cheeseman-Bennett at z = R: 1/(1 - 1/16) - 1 = 1/15 of the thrust; clipped at R/2: 1/3
    assert ground_effect(0.1, 3.0, 0.1) == pytest.approx(3.0 / 15, rel=1e-14)
    assert ground_effect(0.01, 3.0, 0.1) == pytest.approx(1.0, rel=1e-14)
    # directly below, within the contraction (U_c = v_w): the plate force is the upper's thrust
    T, r_ = 10.0, 0.12
    assert downwash(0.05, 0.0, T, r_, r_) == pytest.approx(T, rel=1e-12)
    # far below: U_c = v_w B d / dz, half-width S dz, Gaussian in r
    dz, r = 20.0, 0.5
    r_w = math.sqrt(2) * r_
    v_w = 2 * math.sqrt(T / (2 * AIR_DENSITY * 4 * math.pi * r_**2))
    u = v_w * 5.8 * 2 * r_w / dz * math.exp(-math.log(2) * (r / (0.094 * dz)) ** 2)
    want = 0.5 * AIR_DENSITY * 4 * math.pi * r_**2 * u * u
    assert downwash(dz, r, T, r_, r_) == pytest.approx(want, rel=1e-12)
    assert downwash(-0.5, 0.0, T, r_, r_) == 0.0


# --------------------------------------------------------------------------------------------
# Rotor lag: up with tau_up, down with tau_down


def test_each_rotor_of_one_agent_takes_its_own_time_constant_by_direction():
    h, up, down = 1e-3, 0.03, 0.09
    coef = np.array([[*R.lag_coefficients(up, h), *R.lag_coefficients(down, h)]])
    f = np.array([[1.0, 1.0, 2.0, 2.0]])
    cmd = np.array([[2.0, 0.5, 1.0, 3.0]])  # up, down, down, up
    applied = np.zeros((1, 4))
    R.lag_step(cmd, f, coef, applied, 0)
    taus = np.array([up, down, down, up])
    want = cmd[0] + (np.array([1.0, 1.0, 2.0, 2.0]) - cmd[0]) * np.exp(-h / taus)
    assert np.allclose(f[0], want, rtol=1e-14), f"thrusts {f[0].tolist()}, expected {want.tolist()} (taus {taus})"


# --------------------------------------------------------------------------------------------
# Dryden gusts: the shaping filter's discretisation (scipy.signal), interpolated off the grid


def _dryden_reference(d: DrydenWind, k_max: int) -> np.ndarray:
    """The grid samples ``(k_max+1, N, 3)`` by the docstring: the initial state from
    ``default_rng([seed, 0])``, block b's noise from ``[seed, b+1]``, and the recursion
    ``g[k+1] = a g[k] + sigma sqrt(1 - a^2) xi[k]`` run by ``scipy.signal.lfilter``, with ``a`` from
    the zero-order-hold discretisation of the continuous filter ``1 / (1 + (L/V) s)``."""
    n, B = d.n, DrydenWind.BLOCK
    blocks = k_max // B + 1
    xi = np.concatenate([np.random.default_rng([d.seed, b + 1]).standard_normal((B, n, 3)) for b in range(blocks)])
    xi = np.concatenate([xi[: B - 1], xi[B:]])  # block 0's sample 0 is the initial state: its last draw is unused
    g0 = d.sigma * np.random.default_rng([d.seed, 0]).standard_normal((n, 3))
    out = np.empty((k_max + 1, n, 3))
    for i in range(n):
        for c in range(3):
            tau = d.length_scale[i, c] / d.airspeed
            _, den, _ = signal.cont2discrete(([1.0], [tau, 1.0]), d.dt_gust, method="zoh")
            a = -float(np.ravel(den)[1])
            b = d.sigma[i, c] * math.sqrt(1 - a * a)
            y, _ = signal.lfilter([b], [1.0, -a], xi[:k_max, i, c], zi=[a * g0[i, c]])
            out[0, i, c] = g0[i, c]
            out[1:, i, c] = y
    return out


def test_dryden_gusts_are_the_discretised_filter_interpolated_between_grid_points():
    d = DrydenWind(sigma=(1.5, 1.0, 0.5), length_scale=(3.0, 2.0, 1.0), airspeed=4.0, seed=11, n=2)
    t = np.array([0.0, 0.0025, 0.013, 0.0375, 1.23456, 10.2371, 10.245, 10.2401, 14.9999])  # crosses block 0 -> 1
    got = d.gusts(t)
    k_max = int(np.ceil(t.max() / d.dt_gust)) + 1
    grid = _dryden_reference(d, k_max)
    tg = np.arange(k_max + 1) * d.dt_gust
    for i in range(2):
        for c in range(3):
            want = np.interp(t, tg, grid[:, i, c])
            assert np.allclose(got[:, i, c], want, rtol=1e-12, atol=1e-12), (
                f"agent {i} axis {c}: gusts {got[:, i, c].tolist()}, filter interpolated {want.tolist()}")


def test_dryden_gust_between_two_grid_points_is_their_weighted_mean():
    d = DrydenWind(seed=2, n=1, dt_gust=0.01)
    g = d.gusts(np.array([0.50, 0.51]))[:, 0, 0]
    quarter = d.gusts(np.array([0.5025]))[0, 0, 0]
    want = 0.75 * g[0] + 0.25 * g[1]
    assert quarter == pytest.approx(want, rel=1e-12), f"gust at 0.5025 s {quarter}, 3/4 of 0.50 s + 1/4 of 0.51 s {want}"


@settings(max_examples=40, deadline=None)
@given(f0=st.lists(st.floats(0.0, 10.0), min_size=4, max_size=4), cmd=st.lists(st.floats(0.0, 10.0), min_size=4, max_size=4),
       up=st.floats(1e-3, 0.2), down=st.floats(1e-3, 0.2))
def test_a_rotor_going_up_follows_tau_up_and_going_down_tau_down(f0, cmd, up, down):
    h = 1e-3
    coef = np.array([[*R.lag_coefficients(up, h), *R.lag_coefficients(down, h)]])
    f, c, applied = np.array([f0]), np.array([cmd]), np.zeros((1, 4))
    R.lag_step(c, f, coef, applied, 0)
    for r in range(4):
        tau = up if cmd[r] >= f0[r] else down
        end = cmd[r] + (f0[r] - cmd[r]) * math.exp(-h / tau)
        mean = cmd[r] + (f0[r] - cmd[r]) * tau / h * (1 - math.exp(-h / tau))  # the exact mean over the step
        assert f[0, r] == pytest.approx(end, rel=1e-12, abs=1e-12), f"rotor {r}: {f0[r]} -> {cmd[r]}: end {f[0, r]}"
        assert applied[0, r] == pytest.approx(mean, rel=1e-9, abs=1e-12), f"rotor {r}: mean {applied[0, r]}, {mean}"


# --------------------------------------------------------------------------------------------
# The mixer: the allocation matrix by hand, and its inverse on feasible commands (quick; the
# slow-marked test of tests/physics/test_rotors.py does 200 per preset)


def test_the_allocation_matrix_by_hand():
    p = np.array([[0.2, 0.1, 0.0], [-0.2, 0.1, 0.0], [-0.2, -0.1, 0.0], [0.2, -0.1, 0.0]])
    spin = np.array([1.0, -1.0, 1.0, -1.0])
    A = R.allocation_matrix(p, spin, 0.02)
    want = np.array([[1, 1, 1, 1], [0.1, 0.1, -0.1, -0.1], [-0.2, 0.2, 0.2, -0.2], [0.02, -0.02, 0.02, -0.02]])
    assert np.allclose(A, want, rtol=0, atol=1e-15), f"A = {A.tolist()}, by hand {want.tolist()}"
    # one newton on rotor 0 alone: thrust 1, roll +y_0, pitch -x_0, yaw +k_tau
    assert np.allclose(A @ [1, 0, 0, 0], [1.0, 0.1, -0.2, 0.02])


@pytest.mark.parametrize("preset", ["paper", "cf2", "x2"])
def test_the_mixer_returns_the_rotor_thrusts_of_any_feasible_command(preset):
    from quavmj.physics.airframes import load_airframe

    af = load_airframe(preset)
    Ainv = np.linalg.inv(af.A)[None]
    rng = np.random.default_rng(2)
    f, work = np.zeros((1, 4)), np.zeros((3, 4))
    for _ in range(20):
        f_true = rng.uniform(0.05, 0.95, 4) * af.f_max
        u = af.A @ f_true
        sat = R.mix(*u, Ainv, af.f_max, f, 0, work)
        assert not sat and np.allclose(f[0], f_true, rtol=0, atol=1e-12 * af.f_max), (
            f"{preset}: command {u.tolist()} mixed to {f[0].tolist()}, the thrusts were {f_true.tolist()}")
