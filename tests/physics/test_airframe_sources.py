"""Every value of the cf2 and x2 presets pinned to its source (assets/airframes/*.toml, docs/airframes.md).

Each row: the preset's value, the number as the source gives it (transcribed here from the source,
not from the preset), and the citation tag the preset's line must carry. A value changed in the file
without its citation (or the reverse) fails here."""

from __future__ import annotations

import math
import re
import tomllib
from importlib.resources import files

import numpy as np
import pytest

from quavmj.physics.airframes import load_airframe


def _text(name: str) -> str:
    return (files("quavmj.assets") / "airframes" / f"{name}.toml").read_text()


#: key -> (value from the source, how it follows, citation tag on the key's line)
CF2 = {
    "mass": (0.027, "Landry 2015 / Bitcraze 27 g", "[L]"),
    "inertia": ((16.6e-6, 16.6e-6, 29.3e-6), "Förster 2015 (Crazyswarm physical_constants.c)", "[F]"),
    "f_max": (0.12, "drone-models cf2x_L250 thrust_max", "[D]"),
    "k_tau": (0.005964552, "Förster 2015 THRUST_TO_TORQUE_m", "[F]"),
    "k_f": (2.3e-8, "rotorpy k_eta after Förster", "[R]"),
    "tau_up": (1.0 / 6.8932095506763345, "drone-models cf2x_L250 1/thrust_dyn_coef", "[D]"),
    "tau_down": (1.0 / 6.8932095506763345, "drone-models cf2x_L250 1/thrust_dyn_coef", "[D]"),
    "prop_radius": (0.0231, "gym-pybullet-drones cf2x.urdf", "[G]"),
    "k_d": (1.02506e-6, "rotorpy after Förster", "[R]"),
    "k_z": (7.553e-7, "rotorpy after Förster", "[R]"),
}
ARM_CF2 = 0.046  # m, Förster 2015 (Crazyswarm CRAZYFLIE_ARM_LENGTH); drone-models L = 0.03253 m per axis


def _line(text: str, key: str) -> str:
    m = re.search(rf"^{key}\s*=.*$", text, re.MULTILINE)
    assert m, key
    return m.group(0)


@pytest.mark.parametrize("key", sorted(CF2))
def test_cf2_values_are_their_sources(key):
    text = _text("cf2")
    data = tomllib.loads(text)
    value = data.get(key, data["rotors"].get(key))
    want, _, tag = CF2[key]
    np.testing.assert_allclose(value, want, rtol=1e-4)
    assert tag in _line(text, key), f"{key}: the line does not cite {tag}"
    assert re.search(rf"^#\s+{re.escape(tag)} ", text, re.MULTILINE), f"{tag} is not defined in the file's header"


def test_cf2_geometry_is_the_measured_arm():
    af = load_airframe("cf2")
    np.testing.assert_allclose(np.linalg.norm(af.positions[:, :2], axis=1), ARM_CF2, rtol=1e-3)
    # × configuration: each rotor at 45° between the body axes
    np.testing.assert_allclose(np.abs(af.positions[:, 0]), np.abs(af.positions[:, 1]))
    # the check: rotorpy's k_tau (0.0339 m) was 5.7× this one
    assert 0.0339130435 / af.k_tau == pytest.approx(5.69, abs=0.01)
    assert af.thrust_max / (af.mass * 9.8) == pytest.approx(4 * 0.12 / (0.027 * 9.8))
    # Förster's inertia obeys the triangle inequality (rotorpy's did not)
    J = af.inertia
    assert J[0] + J[1] > J[2]


#: the x2 preset: mujoco_menagerie skydio_x2/x2.xml ([M]) and what this preset assumes ([A])
X2 = {
    "mass": (1.325, "[M]"),
    "f_max": (13.0, "[M]"),
    "k_tau": (0.0201, "[M]"),
    "tau_up": (0.03, "[A]"),
    "tau_down": (0.03, "[A]"),
    "k_f": (1.0744e-5, "[A]"),
    "prop_radius": (0.12, "[A]"),
}


@pytest.mark.parametrize("key", sorted(X2))
def test_x2_values_are_their_sources(key):
    text = _text("x2")
    data = tomllib.loads(text)
    value = data.get(key, data["rotors"].get(key))
    want, tag = X2[key]
    np.testing.assert_allclose(value, want, rtol=1e-4)
    assert tag in _line(text, key), f"{key}: the line does not cite {tag}"


def test_x2_numbers_follow_from_the_menagerie_file():
    af = load_airframe("x2")
    # the menagerie's four 0.25 kg rotor ellipsoids and its 0.325 kg body
    assert af.mass == pytest.approx(4 * 0.25 + 0.325)
    # k_f is the assumed 13 N at 1100 rad/s
    assert af.k_f == pytest.approx(13.0 / 1100.0**2, rel=1e-3)
    # hover 3.2496 N a rotor in the menagerie file (≈ 1.325 kg · 9.81 / 4)
    assert af.mass * 9.81 / 4 == pytest.approx(3.2496, rel=1e-3)
    assert math.isclose(np.abs(af.positions[:, 1]).max(), 0.18)
