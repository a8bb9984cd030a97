"""Closed loop of the formation controller on the eq.-(1) reference model (RK4, MuJoCo-free),
paper scenario of controllers/README.md §3."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quavmj.physics import reference_model as model
from quavmj.controllers.formation import FormationController
from quavmj.controllers.interface import Observation
from quavmj.controllers.params import FormationParams, TriggerParams

# controllers/README.md §3 nominal disturbance table (agents 0..3).
A1 = np.array([[0.3, 1.2, 1.3], [1.2, 1.3, 1.1], [1.2, 1.1, 1.2], [1.1, 1.3, 1.2]])
W1 = np.array([[0.4, 0.3, 0.5], [0.1, 0.2, 0.4], [0.3, 0.3, 0.3], [0.4, 0.3, 0.5]])
A2 = np.array([[1.1, 1.2, 1.2], [1.1, 1.1, 1.1], [1.3, 1.1, 1.2], [1.4, 1.2, 1.3]])
W2 = np.array([[0.5, 0.1, 0.4], [0.2, 0.3, 0.1], [0.3, 0.1, 0.4], [0.5, 0.2, 0.1]])


def leader(t: float) -> tuple[np.ndarray, np.ndarray]:
    """y₀(t) and its analytic derivative (controllers/README.md §3)."""
    w = np.pi / 8
    return (np.array([0.5 * np.sin(w * t), 0.5 * np.cos(w * t), 0.1 * t]),
            np.array([0.5 * w * np.cos(w * t), -0.5 * w * np.sin(w * t), 0.1]))


def run_paper(params: FormationParams, duration: float) -> dict[str, np.ndarray]:
    """controllers/README.md §11 loop on eq. (1) with RK4; D₂ torque held in the world frame over the step."""
    ctrl = FormationController(params)
    n, h = ctrl.n, ctrl.dt
    steps = int(round(duration / h))
    mass, inertia = 1.4, np.array([0.0211, 0.0219, 0.0366])
    x = np.zeros((n, 12))
    x[:, 0:3] = np.asarray(params.offsets)
    thrust, torque = np.zeros(n), np.zeros((n, 3))
    log = {k: np.empty((steps, n, 3)) for k in ("pos", "ref", "vel", "euler", "omega",
                                                 "dist_p", "dist_att", "d_hat_p", "d_hat_att")}
    log["signals"] = np.empty((steps, *ctrl.signals.shape))
    for k in range(steps):
        t = k * h
        y0, y0d = leader(t)
        obs = Observation(x[:, 0:3].copy(), x[:, 3:6].copy(), x[:, 6:9].copy(), x[:, 9:12].copy(),
                          y0, y0d)
        if k == 0:
            ctrl.reset(t, obs)
        ctrl.step(k, t, obs, thrust, torque)
        d1, d2 = A1 * np.sin(W1 * t), A2 * np.cos(W2 * t)
        force, wtorque = model.disturbance_wrench(d1, d2, x[:, 6:9], mass=mass, inertia=inertia)
        log["pos"][k], log["vel"][k], log["euler"][k], log["omega"][k] = (
            obs.pos, obs.vel, obs.euler, obs.omega)
        log["ref"][k] = y0 + np.asarray(params.offsets)
        log["dist_p"][k], log["dist_att"][k] = d1, d2
        log["signals"][k] = ctrl.signals
        x = model.rk4_step(x, h, thrust, torque, force, wtorque, mass=mass, inertia=inertia)
    log["t"] = np.arange(steps) * h
    log["counts_p"], log["counts_att"] = ctrl.counts()["p"], ctrl.counts()["att"]
    log["layout"] = ctrl.signal_layout
    log["leader"] = np.array([leader(t)[0] for t in log["t"]])
    return log


def min_margins(log, params: FormationParams) -> dict[str, float]:
    """Distance to the nearest bound per constraint group over the run (negative = violated)."""
    b = params.constraints.evaluate(log["t"], log["leader"], 4)
    out = {}
    for g, x in zip(("p1", "p2", "att1", "att2"), ("pos", "vel", "euler", "omega")):
        lo, hi = b[g]
        out[g] = float(np.min(np.minimum(log[x] - lo, hi - log[x])))
    return out


def _params(mode: str = "aetm") -> FormationParams:
    return FormationParams(trigger_p=TriggerParams(mode=mode), trigger_att=TriggerParams(mode=mode))


def test_first_three_seconds_hold_constraints_and_converge():
    p = _params()
    log = run_paper(p, 3.0)
    margins = min_margins(log, p)
    assert all(m > 0 for m in margins.values()), margins
    assert margins["p1"] > 1.9 and margins["p2"] > 1.5 and margins["att2"] > 1.5
    err = np.linalg.norm(log["pos"] - log["ref"], axis=2)
    np.testing.assert_allclose(err[0], 0.5, atol=1e-12)  # every agent starts 0.5 m off
    assert err[-1].max() < 0.05
    sd = log["signals"][:, :, log["layout"]["sigma_d"]]
    # G1 is active for Q1 at t = 0 (45° demand) and the tilt stays below π/6.
    np.testing.assert_allclose(np.abs(sd[0, 0, :2]).max(), 0.9 * np.pi / 6)
    assert np.abs(log["euler"][:, :, :2]).max() < np.pi / 6
    # After t_s the position estimate follows the true disturbance.
    late = log["t"] > 2.5
    dhat = log["signals"][late][:, :, log["layout"]["dist_est_p"]]
    assert np.abs(dhat - log["dist_p"][late]).max() < 0.1
    thrust = log["signals"][:, :, log["layout"]["thrust"]]
    assert thrust.min() > 0


@pytest.mark.slow
def test_paper_scenario_40s_tracks_holds_constraints_and_orders_triggers():
    counts = {}
    for mode in ("aetm", "fixed", "time"):
        p = _params(mode)
        log = run_paper(p, 40.0)
        margins = min_margins(log, p)
        assert all(m > 0 for m in margins.values()), (mode, margins)
        err = np.linalg.norm(log["pos"] - log["ref"], axis=2)
        assert err[log["t"] >= 10.0].max() < 0.01, mode
        counts[mode] = (log["counts_p"][1], log["counts_att"][1])
    assert counts["time"] == (40000, 40000)
    for loop in (0, 1):
        assert counts["time"][loop] > counts["fixed"][loop] > counts["aetm"][loop], counts


_NOJIT_SCRIPT = """
import sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_controller_closed_loop import run_paper, _params
log = run_paper(_params(), {duration})
np.savez({out!r}, pos=log["pos"], signals=log["signals"])
"""


def test_plain_numpy_path_matches_jitted_kernel(tmp_path):
    """NUMBA_DISABLE_JIT=1 runs the same code as plain numpy: both agree to 1e-12."""
    import os
    import pathlib
    import subprocess
    import sys

    duration = 0.3
    out = tmp_path / "nojit.npz"
    script = _NOJIT_SCRIPT.format(tests=str(pathlib.Path(__file__).parent), duration=duration,
                                  out=str(out))
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    subprocess.run([sys.executable, "-c", script], check=True, env=env, timeout=300)
    ref = np.load(out)
    log = run_paper(_params(), duration)
    np.testing.assert_allclose(log["pos"], ref["pos"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(log["signals"], ref["signals"], rtol=1e-12, atol=1e-12)


def test_literal_signs_of_44_65_cross_a_barrier_within_a_quarter_second():
    """Correction #5 (controllers/README.md §13): the paper's + signs on 3μ and (β/2)N⁻¹ diverge at about 0.22 s."""
    p = dataclasses.replace(_params(), literal_signs=True)
    with np.errstate(all="ignore"):
        log = run_paper(p, 0.3)
    lay = log["layout"]
    m = np.concatenate([log["signals"][:, :, lay[g]] for g in
                        ("margin_p2", "margin_att1", "margin_att2")], axis=2).min(axis=(1, 2))
    crossed = np.flatnonzero(~(m > 0))
    assert crossed.size and 0.1 < log["t"][crossed[0]] < 0.25
    ok = run_paper(_params(), 0.3)["signals"][:, :, lay["margin_att2"]]
    assert ok.min() > 1.5
