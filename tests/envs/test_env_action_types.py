"""The environments' action types (issue 40): hover-centred spaces sized from the airframe, the compiled
attitude and velocity loops tracking what the policy commands, the API checkers for every type, and
random attitude actions surviving hover. Needs the ``rl`` extra."""

from __future__ import annotations

import math

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium", reason="the environments need the rl extra: pip install -e '.[rl]'")
pytest.importorskip("pettingzoo", reason="the environments need the rl extra: pip install -e '.[rl]'")

import quavmj.envs  # noqa: F401
from quavmj.config.schema import ConfigError
from quavmj.envs import FormationEnv, FormationParallelEnv

CALM = {"duration": 2.0, "disturbance": []}  # hover with nothing pushing: what the loops do is all there is
ROTORS = {"airframe.model": "rotors", "airframe.preset": "paper"}
G = 9.8


def held(env: FormationEnv, action: np.ndarray, seconds: float) -> list[dict]:
    env.reset(seed=0)
    infos = []
    for _ in range(round(seconds / env.episode.config.control_period)):
        _, _, term, _, info = env.step(action)
        assert not term, info.get("message")
        infos.append(info)
    return infos


def test_spaces_are_centred_on_hover_with_half_ranges_from_the_airframe_and_constraints():
    # hover: m = 1.4 kg, thrust_max 48 N, attitude bound pi/6, rate bound 4 + 10 exp(-t) over 5 s, speed 4 + sin
    att = FormationEnv("hover", action_type="attitude").episode.actions
    mg = 1.4 * G
    np.testing.assert_allclose(att.mid, np.tile([0.0, 0.0, 0.0, mg], (4, 1)))
    rate = 0.5 * (4 + 10 * math.exp(-5.0))  # the least yaw-rate bound, at the last decision (t = 5 s)
    np.testing.assert_allclose(att.half, np.tile([0.8 * math.pi / 6, 0.8 * math.pi / 6, rate, mg], (4, 1)),
                               rtol=1e-3)
    vel = FormationEnv("hover", action_type="velocity").episode.actions
    np.testing.assert_allclose(vel.mid, 0.0)
    np.testing.assert_allclose(vel.half, np.tile([2.0, 2.0, 2.0, rate], (4, 1)), rtol=1e-3)
    # a heavy airframe: the thrust's half-range is what is left above hover, and the tilt the one it can hold
    heavy = FormationEnv("hover", {"airframe.mass": 4.6}, action_type="attitude").episode.actions
    np.testing.assert_allclose(heavy.half[0, 3], 48 - 4.6 * G)
    np.testing.assert_allclose(heavy.half[0, 0], math.acos(4.6 * G / 48))
    rot = FormationEnv("hover", ROTORS, action_type="rotors").episode
    f_max = rot.base.airframe.rotors().f_max
    m = rot.nominal["mass"][0]
    np.testing.assert_allclose(rot.actions.mid, m * G / 4)
    np.testing.assert_allclose(rot.actions.half, min(m * G / 4, f_max - m * G / 4))
    # "wrench" and the default are today's map
    np.testing.assert_array_equal(FormationEnv("hover", action_type="wrench").episode.actions.mid,
                                  FormationEnv("hover").episode.actions.mid)


def test_zero_action_is_hover_for_every_type():
    for kind, over in (("attitude", CALM), ("velocity", CALM), ("rotors", {**CALM, **ROTORS})):
        env = FormationEnv("hover", over, action_type=kind)
        infos = held(env, np.zeros((4, 4)), 1.0)
        err = np.abs(infos[-1]["pos_err"]).max()
        assert err < 0.01, (kind, err)  # started at the reference, at rest: it stays there
        if kind == "attitude":
            np.testing.assert_allclose(infos[-1]["thrust"], 1.4 * G)  # T itself, not projected


def test_attitude_loop_tracks_roll_pitch_and_yaw_rate():
    env = FormationEnv("hover", {"duration": 2.0, "disturbance": [], "safety.max_distance": 100.0},
                       action_type="attitude", terminate_on_violation=False)
    half = env.episode.actions.half[0]
    # roll alone, then pitch alone, settle on the command (J e'' + k_W e' + k_R e = 0 at 20 rad/s, critically
    # damped). Both at once differ from ZYX at second order: b1d is Lee's projection of the heading.
    for axis, value in ((0, 0.5), (1, -0.25)):
        a = np.zeros((4, 4))
        a[:, axis] = value
        euler = held(env, a, 0.6)[-1]["euler"]
        np.testing.assert_allclose(euler[:, axis], value * half[axis], atol=1e-4)
        np.testing.assert_allclose(euler[:, 1 - axis], 0.0, atol=1e-4)
    # the yaw turns at the commanded rate (its slope over the last 0.5 s) ...
    infos = held(env, np.tile([0.0, 0.0, 0.5, 0.0], (4, 1)), 1.0)
    yaw = np.unwrap(np.array([i["euler"][0, 2] for i in infos]))
    t = np.array([i["t"] for i in infos])
    slope = np.polyfit(t[-50:], yaw[-50:], 1)[0]
    assert slope == pytest.approx(0.5 * half[2], rel=0.01)
    # ... and lags it by k_W / k_R = 2 zeta / omega_R = 0.1 s (Omega_d = 0)
    assert yaw[-1] == pytest.approx(0.5 * half[2] * (t[-1] - 0.1), abs=0.01)


def test_velocity_loop_tracks_the_commanded_velocity_within_the_tilt_limit():
    env = FormationEnv("hover", {"duration": 3.0, "disturbance": []}, action_type="velocity",
                       terminate_on_violation=False)
    half = env.episode.actions.half[0]
    infos = held(env, np.tile([0.5, -0.25, 0.1, 0.0], (4, 1)), 2.0)
    v = infos[-1]["vel"]
    np.testing.assert_allclose(v, np.tile([0.5 * half[0], -0.25 * half[1], 0.1 * half[2]], (4, 1)), atol=0.02)
    # a full-scale step: the thrust axis stays within the tilt limit all the way
    infos = held(env, np.tile([1.0, 1.0, 0.0, 0.0], (4, 1)), 0.5)
    tilt = np.array([np.arccos(np.cos(i["euler"][:, 0]) * np.cos(i["euler"][:, 1])) for i in infos])
    assert tilt.max() <= env.episode.tilt_max * 1.05


@pytest.mark.parametrize("kind", ["wrench", "rotors", "attitude", "velocity"])
def test_check_env_and_parallel_api_test_pass(kind):
    from gymnasium.utils.env_checker import check_env
    from pettingzoo.test import parallel_api_test

    over = {"duration": 0.5, **(ROTORS if kind == "rotors" else {})}
    env = gymnasium.make("quavmj/Hover-v0", overrides=over, action_type=kind)
    check_env(env.unwrapped)
    parallel_api_test(FormationParallelEnv("hover", over, action_type=kind, reset_ranges=True), num_cycles=60)


def test_random_attitude_actions_survive_a_second_of_hover_on_average():
    """The issue's "done when": 20 episodes of uniform random attitude actions on Hover-v0 (its reset
    draws, its disturbances) last >= 1 s on average (measured: about 1.7 s, most ending in a collision)."""
    env = gymnasium.make("quavmj/Hover-v0", action_type="attitude").unwrapped
    lengths = []
    for seed in range(20):
        env.reset(seed=seed)
        env.action_space.seed(seed)
        while True:
            _, _, term, trunc, info = env.step(env.action_space.sample())
            if term or trunc:
                break
        lengths.append(info["t"])
    assert np.mean(lengths) >= 1.0, lengths
    # the wrench type's random actions do not (the first observation: the first step ends it)
    wrench = gymnasium.make("quavmj/Hover-v0").unwrapped
    wrench.reset(seed=0)
    wrench.action_space.seed(0)
    assert wrench.step(wrench.action_space.sample())[2]


@pytest.mark.parametrize("kwargs, match", [
    ({"action_type": "rpm"}, r"action_type: must be one of wrench, rotors, attitude, velocity"),
    ({"action_type": "rotors"}, r"action_type: 'rotors' needs airframe.model = 'rotors'"),
])
def test_bad_action_type_is_one_line(kwargs, match):
    with pytest.raises(ConfigError, match=match) as err:
        FormationEnv("hover", **kwargs)
    assert "\n" not in str(err.value)
