"""The realizable variant's scenario keys: validation, its default gains in the resolved scenario, and
what the composition layer tells the controller (the command delay)."""

from __future__ import annotations

import math

import pytest

import quavmj
from quavmj.config.inert import InertKeyWarning
from quavmj.config.schema import ConfigError
from quavmj.simulation.compose import build_controller


def test_variant_and_settings_are_checked_with_the_key_named():
    with pytest.raises(ConfigError, match=r"controller.variant: 'nope' is not one of 'paper', 'realizable'"):
        quavmj.load_scenario("paper", {"controller.variant": "nope"})
    with pytest.raises(ConfigError, match=r"controller.realizable.aw_rate: 0.0 must be > 0"):
        quavmj.load_scenario("paper", {"controller.variant": "realizable", "controller.realizable.aw_rate": 0.0})
    with pytest.raises(ConfigError, match=r"controller.realizable.eta_cmd: -1.0 must be > 0 s"):
        quavmj.load_scenario("paper", {"controller.realizable.eta_cmd": -1.0})
    with pytest.raises(ConfigError, match=r"controller.realizable.trigger_budget: -0.001 must be >= 0 m"):
        quavmj.load_scenario("paper", {"controller.realizable.trigger_budget": -0.001})


def test_the_resolved_scenario_states_the_variants_gains():
    paper = quavmj.load_scenario("paper")
    assert paper.controller.variant == "paper" and paper.controller.attitude.k3 == 10.0  # untouched
    real = quavmj.load_scenario("paper", {"controller.variant": "realizable", "controller.position.k2": 3.0})
    c = real.controller
    assert (c.position.k1, c.position.k2, c.attitude.k3, c.attitude.k4) == (1.0, 3.0, 4.0, 20.0)
    assert c.guards.tilt_max == pytest.approx(0.6 * math.pi / 6)
    assert (c.observer_p.mode, c.observer_att.mode) == ("fixed", "fixed")  # README §16.6
    assert (c.filters.eta_att1, c.filters.eta_att2, c.filters.eta_p) == (0.05, 0.03, 0.02)


def test_the_controller_is_told_the_command_links_delay():
    radio = quavmj.load_scenario("paper", {"controller.variant": "realizable", "network.command_link": "radio",
                                           "network.commands.latency": 0.012})
    ctrl = build_controller(radio)
    assert ctrl.params.command_delay == 0.012 and ctrl.kernel_args[2].delay == 12
    assert ctrl.kernel_args[3].buf.shape[0] == 13  # D + 1 slots
    with pytest.warns(InertKeyWarning, match="network.commands"):  # said, and ignored: no radio
        onboard = build_controller(quavmj.load_scenario("paper", {"controller.variant": "realizable",
                                                                  "network.commands.latency": 0.012}))
    assert onboard.params.command_delay == 0.0 and onboard.kernel_args[2].delay == 0
    paper = build_controller(quavmj.load_scenario("paper"))
    assert len(paper.kernel_args) == 2  # the published design's kernel and records, as before


def test_the_controller_is_told_the_ideal_airframes_command_lag():
    """airframe.command_lag (lag_stage) reaches the controller as its actuator lag tau_m, as a rotor
    airframe's tau_m does; without it the ideal airframe has no lag to invert (None, as before)."""
    from types import SimpleNamespace

    import numpy as np

    from quavmj.simulation.controller_binding import airframe

    w = SimpleNamespace(mass=np.full(4, 1.4), inertia=np.ones((4, 3)), thrust_max=np.full(4, 40.0),
                        torque_max=np.ones((4, 3)))
    lagged = airframe(w, quavmj.load_scenario("paper", {"airframe.command_lag": 0.013}))
    assert lagged.tau_m.tolist() == [0.013] * 4 and lagged.allocation is None
    assert airframe(w, quavmj.load_scenario("paper")).tau_m is None
    rotors = airframe(w, quavmj.load_scenario("paper", {"airframe.model": "rotors", "airframe.tau_m": 0.04}))
    assert rotors.tau_m.tolist() == [0.04] * 4
