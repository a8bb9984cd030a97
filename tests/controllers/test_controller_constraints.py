"""State constraints of controllers/README.md §3: the bound form, its derivative and the paper values."""

import numpy as np

from quavmj.controllers.constraints import Bound, StateConstraints, bound_value, evaluate_bounds
from quavmj.controllers.params import PAPER_OFFSETS


def test_paper_bounds_at_hand_times():
    sc = StateConstraints.paper(PAPER_OFFSETS)
    t = np.array([0.0, 2.0])
    leader = np.array([[0.0, 0.5, 0.0], [1.0, 2.0, 3.0]])
    b = sc.evaluate(t, leader)
    lo, hi = b["p1"]
    np.testing.assert_allclose(hi[0, 0], [5, 3, 2] + leader[0])  # U_1 of controllers/README.md §3
    np.testing.assert_allclose(lo[1, 3], [-6, -2, -2] + leader[1])  # L_4
    lo, hi = b["p2"]
    np.testing.assert_allclose(hi[1], 4 + np.sin(0.8))
    np.testing.assert_allclose(lo[1], -4 - np.sin(0.8))
    lo, hi = b["att1"]
    np.testing.assert_allclose(hi[0, 2], [np.pi / 6, np.pi / 6, np.pi])
    lo, hi = b["att2"]
    np.testing.assert_allclose(hi[:, 1], [[14] * 3, [4 + 10 * np.exp(-2)] * 3])
    np.testing.assert_allclose(lo[:, 1], -hi[:, 1])


def test_kernel_form_and_analytic_derivative():
    bnd = Bound(const=1.0, sin_amp=(0.5, 1.0, 2.0), sin_freq=0.7, sin_phase=0.2, exp_amp=-3.0,
                exp_rate=(1.0, 2.0, 0.5))
    c = np.stack([bnd.pack(2)[None], bnd.pack(2)[None]], axis=1)  # (1 group, 2 sides, 6, N, 3)
    for t in (0.0, 0.3, 4.0):
        b, bd = bound_value(c, 0, 0, t)
        np.testing.assert_allclose(
            b, 1.0 + np.array([0.5, 1, 2]) * np.sin(0.7 * t + 0.2)
            - 3 * np.exp(-np.array([1.0, 2.0, 0.5]) * t) + np.zeros((2, 3)), rtol=1e-14)
        bp, _ = bound_value(c, 0, 0, t + 1e-6)
        bm, _ = bound_value(c, 0, 0, t - 1e-6)
        np.testing.assert_allclose(bd, (bp - bm) / 2e-6, rtol=1e-6, atol=1e-8)
        vb, vbd = bnd.value(np.array([t]), 2)
        np.testing.assert_allclose(vb[0], b, rtol=1e-15)
        np.testing.assert_allclose(vbd[0], bd, rtol=1e-15)


def test_all_groups_kernel_matches_per_bound_form():
    sc = StateConstraints.paper(PAPER_OFFSETS)
    cons = sc.pack(4)
    out = np.empty((4, 2, 2, 4, 3))
    for t in (0.0, 1.7, 30.0):
        evaluate_bounds(cons, t, out)
        for g in range(4):
            for side in range(2):
                b, bd = bound_value(cons, g, side, t)
                np.testing.assert_allclose(out[g, side, 0], b, rtol=1e-15, atol=1e-15)
                np.testing.assert_allclose(out[g, side, 1], bd, rtol=1e-15, atol=1e-15)


def test_the_all_groups_kernel_keeps_each_axis_phase_against_the_closed_form():
    """evaluate_bounds reuses a sin/cos between axes that share frequency *and* phase: axes with one
    frequency and three phases must each get their own, b = 4 + sin(0.4t + φ_c), ḃ = 0.4 cos(0.4t + φ_c)."""
    phase = np.array([0.0, 1.0, 2.5])
    grp = {"upper": Bound(const=4.0, sin_amp=1.0, sin_freq=0.4, sin_phase=phase.tolist())}
    sc = StateConstraints.paper(PAPER_OFFSETS)
    from dataclasses import replace

    from quavmj.controllers.constraints import ConstraintGroup

    sc = replace(sc, p2=ConstraintGroup(upper=grp["upper"], lower=sc.p2.lower))
    out = np.empty((4, 2, 2, 4, 3))
    for t in (0.0, 1.7, 30.0):
        evaluate_bounds(sc.pack(4), t, out)
        np.testing.assert_allclose(out[1, 0, 0], np.broadcast_to(4.0 + np.sin(0.4 * t + phase), (4, 3)), rtol=1e-15)
        np.testing.assert_allclose(out[1, 0, 1], np.broadcast_to(0.4 * np.cos(0.4 * t + phase), (4, 3)),
                                   rtol=1e-14, atol=1e-15)
