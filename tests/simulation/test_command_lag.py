"""``airframe.command_lag``: a first-order lag on the ideal airframe's commanded thrust and torques.

Against a hand solution: a thrust step from m g to 2 m g at t0 on a level quad with no disturbance
gives ``F = m g (2 - e^{-(t-t0)/tau})``, so the vertical velocity is ``g [(t-t0) - tau (1 - e^{-(t-t0)/tau})]``
(without the lag: ``g (t - t0)``). The stage applies the lag's exact mean over each step, so the
impulse is exact and the velocity agrees to the integrator's rounding.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import quavmj
from quavmj.config.schema import ConfigError

G = 9.8
T0 = 0.1  # s, the step


class ThrustStep:
    """Level hover thrust, doubled from T0; zero torque (no controller loops: onboard, every call)."""

    kernel = None
    kernel_args = ()
    loops = ()

    def __init__(self, n):
        self.n = n
        self.signals = np.zeros((n, 1))
        self.signal_layout = {"thrust_ratio": slice(0, 1)}
        self.transmitted = np.zeros((n, 0))

    def reset(self, t, obs, airframe, h):
        self.m = airframe.mass[0]

    def step(self, k, t, obs, thrust, torque):
        thrust[:] = self.m * G * (2.0 if t >= T0 - 1e-9 else 1.0)
        torque[:] = 0.0


def _vz(lag: float) -> tuple[np.ndarray, np.ndarray]:
    over = {"duration": 0.4, "disturbance": [], "agents.n": 1, "agents.offsets": [[0.0, 0.0, 0.0]],
            "agents.init_pos": [[0.0, 0.0, 1.0]], "graph.kind": "chain", "output.log_every": 1,
            "physics.gravity": G, "airframe.command_lag": lag}
    sc = quavmj.load_scenario("hover", over)
    run = quavmj.run(sc, controller=ThrustStep(1))
    assert run.status == "ok", run.message
    return np.asarray(run.series["t"]), np.asarray(run.series["vel"])[:, 0, 2]


def _expected(t: np.ndarray, tau: float) -> np.ndarray:
    s = np.clip(t - T0, 0.0, None)
    return G * (s - tau * (1.0 - np.exp(-s / tau))) if tau > 0 else G * s


@pytest.mark.parametrize("tau", [0.0, 0.02, 0.05])
def test_a_thrust_step_through_the_lag_matches_the_hand_solution(tau):
    t, vz = _vz(tau)
    want = _expected(t, tau)
    assert np.abs(vz - want).max() < 1e-6 * G
    if tau > 0:  # the lag is visible: at t0 + tau the quad is behind the unlagged one by g tau (1 - 1/e)
        i = int(np.argmin(np.abs(t - (T0 + tau))))
        assert G * (t[i] - T0) - vz[i] == pytest.approx(G * tau * (1 - math.exp(-1)), rel=0.05)


@pytest.mark.parametrize("bad", [-0.01, float("nan"), "fast"])
def test_a_bad_command_lag_is_one_error_naming_the_key(bad):
    with pytest.raises(ConfigError, match="command_lag"):
        quavmj.load_scenario("paper", {"airframe.command_lag": bad})


def test_the_command_lag_is_for_the_ideal_airframe():
    with pytest.raises(ConfigError, match="command_lag.*tau_m"):
        quavmj.load_scenario("paper", {"airframe.command_lag": 0.01, "airframe.model": "rotors"})


def test_the_lag_stage_is_in_the_loop_only_when_asked():
    from quavmj.simulation.pipeline import select

    off = [s.kernel for s in select(quavmj.load_scenario("paper"))]
    on = [s.kernel for s in select(quavmj.load_scenario("paper", {"airframe.command_lag": 0.01}))]
    assert "quavmj.simulation.stages.core:actuation" in off and not any("stages.lag:" in k for k in off)
    assert "quavmj.simulation.stages.lag:actuation" in on and "quavmj.simulation.stages.core:actuation" not in on
