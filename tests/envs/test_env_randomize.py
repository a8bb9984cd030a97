"""What ``reset(seed=s)`` draws (issue 40): initial errors and disturbance phases for the registered
environments, the domain randomisation of ``randomize=``; same seed same episode, other seeds other
episodes, in the gymnasium, vector and PettingZoo environments; bad input one line."""

from __future__ import annotations

import math

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium", reason="the environments need the rl extra: pip install -e '.[rl]'")
pytest.importorskip("pettingzoo", reason="the environments need the rl extra: pip install -e '.[rl]'")

import quavmj.envs  # noqa: F401
from quavmj.config.scenario import scenario_table
from quavmj.config.schema import ConfigError
from quavmj.envs import FormationEnv, FormationParallelEnv, FormationVectorEnv
from quavmj.envs.randomize import ResetRanges
from quavmj.physics.disturbances import PAPER_A1, PAPER_W1

SHORT = {"duration": 0.3}


def rollout(env, seed: int, steps: int = 10) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rows = [obs]
    for _ in range(steps):
        obs = env.step(np.zeros(env.action_space.shape))[0]
        rows.append(obs)
    return np.array(rows)


def test_registered_envs_draw_the_initial_errors_within_the_stated_ranges():
    env = gymnasium.make("quavmj/Hover-v0", overrides=SHORT).unwrapped
    r = ResetRanges()
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        d = info["randomized"]
        # hover starts on the reference: the observed position error is the drawn one, to rounding
        np.testing.assert_allclose(obs[:, 0:3], d["init_pos_err"], atol=1e-12)
        np.testing.assert_allclose(obs[:, 3:6], d["init_vel_err"], atol=1e-12)
        assert np.abs(d["init_pos_err"]).max() <= r.pos and np.abs(d["init_vel_err"]).max() <= r.vel
        assert np.abs(d["init_euler_err"][:, :2]).max() <= r.tilt and np.abs(d["init_euler_err"][:, 2]).max() <= r.yaw
        np.testing.assert_allclose(env.episode.run.w.euler, d["init_euler_err"], atol=1e-9)  # level, yaw 0 + drawn
        assert np.abs(d["init_pos_err"]).max() > 0.05  # drawn, not zero
    # a plain FormationEnv keeps the scenario's own initial state (and today's episodes)
    plain = FormationEnv("hover", SHORT)
    obs, info = plain.reset(seed=1)
    assert "randomized" not in info and np.abs(obs[:, 0:6]).max() == 0.0


def test_the_drawn_state_is_the_episode_of_a_scenario_that_starts_there():
    """The drawn state is set in a scene composed for the scenario's own; a scenario that names that state
    (and the drawn disturbance) composes its own scene: the two episodes are the same, bit for bit."""
    a = FormationEnv("hover", SHORT, action_type="attitude", reset_ranges=True)
    obs_a, _ = a.reset(seed=5)
    sc = a.episode.sc
    b = FormationEnv("hover", {**SHORT, "agents.init_pos": sc.agents.init_pos, "agents.init_vel": sc.agents.init_vel,
                               "agents.init_euler": sc.agents.init_euler,
                               "disturbance": scenario_table(sc)["disturbance"]}, action_type="attitude")
    obs_b, _ = b.reset(seed=5)
    np.testing.assert_array_equal(obs_a, obs_b)
    rng = np.random.default_rng(1)
    for _ in range(20):
        act = rng.uniform(-1, 1, (4, 4))
        np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])


def test_paper_disturbance_phases_are_drawn_per_seed_as_the_atlas_draws_them():
    env = gymnasium.make("quavmj/Formation-v0", overrides=SHORT).unwrapped
    _, info = env.reset(seed=3)
    ph1 = info["randomized"]["disturbance0_ph1"]
    assert ph1.shape == (4, 3) and (ph1 >= 0).all() and (ph1 < 2 * math.pi).all()
    env.step(np.zeros((4, 4)))
    # D1(t = 0) of agent i, axis c: a1 sin(w1·0 + ph1) with the paper's amplitudes (the run's first log row)
    d0 = env.episode.run.w.log_dist_true_p[0]
    expected = np.array(PAPER_A1) * np.sin(ph1)
    assert np.allclose(d0, expected) or np.allclose(d0, expected * env.episode.nominal["mass"][:, None])
    env.reset(seed=3)
    for _ in range(20):
        env.step(np.zeros((4, 4)))
    row = 199  # the last logged step of 20 decisions of 10 steps
    t = row * env.episode.sc.physics.timestep
    expected = np.array(PAPER_A1) * np.sin(np.array(PAPER_W1) * t + ph1)
    d = env.episode.run.w.log_dist_true_p[row]
    assert np.allclose(d, expected) or np.allclose(d, expected * env.episode.nominal["mass"][:, None])
    _, other = env.reset(seed=4)
    assert np.abs(other["randomized"]["disturbance0_ph1"] - ph1).max() > 0.1


def test_same_seed_same_episode_other_seed_other_episode_gymnasium_and_pettingzoo():
    env = gymnasium.make("quavmj/Hover-v0", overrides=SHORT, action_type="attitude").unwrapped
    a, b, c = rollout(env, 11), rollout(env, 11), rollout(env, 12)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-2
    par = FormationParallelEnv("hover", SHORT, action_type="attitude", reset_ranges=True)
    p1 = par.reset(seed=11)[0]
    np.testing.assert_array_equal(np.stack([p1[f"quad_{i}"] for i in range(4)]), a[0])
    p2 = par.reset(seed=12)[0]
    assert np.abs(p2["quad_0"] - p1["quad_0"]).max() > 1e-2
    from pettingzoo.test import parallel_seed_test

    parallel_seed_test(lambda: FormationParallelEnv("hover", SHORT, action_type="attitude", reset_ranges=True),
                       num_cycles=20)


def test_same_seed_same_episode_other_seed_other_episode_vector():
    kw = {"scenario": "hover", "overrides": SHORT, "action_type": "attitude", "reset_ranges": True}
    vec = FormationVectorEnv(num_envs=2, workers=2, **kw)
    try:
        o1, _ = vec.reset(seed=7)
        o2, _ = vec.reset(seed=7)
        np.testing.assert_array_equal(o1, o2)
        assert np.abs(o1[0] - o1[1]).max() > 1e-2  # copy i gets seed + i: another episode
        single = FormationEnv("hover", SHORT, action_type="attitude", reset_ranges=True)
        np.testing.assert_array_equal(single.reset(seed=8)[0], o1[1])
        o3, _ = vec.reset(seed=9)
        assert np.abs(o3 - o1).max() > 1e-2
    finally:
        vec.close()


def test_domain_randomisation_draws_each_quantity_into_the_episode_and_its_info():
    ranges = {"mass": (0.8, 1.2), "inertia": (0.5, 2.0), "drag": (0.1, 0.3), "wind": (1.0, 3.0),
              "sensor_noise": (0.001, 0.01), "latency": (0.002, 0.01), "loss": (0.1, 0.3)}
    env = FormationEnv("hover", SHORT, randomize=ranges)
    seen = []
    for seed in (1, 2):
        _, info = env.reset(seed=seed)
        d, sc = info["randomized"], env.episode.sc
        w = env.episode.run.w
        m = env.episode.airframe().mass
        np.testing.assert_allclose(m, d["mass"])  # the plant flies the drawn mass
        assert ((d["mass"] >= 0.8 * 1.4) & (d["mass"] <= 1.2 * 1.4)).all() and np.ptp(d["mass"]) > 0
        np.testing.assert_allclose(env.episode.airframe().inertia, d["inertia"])
        ratio = d["inertia"] / np.array([0.0211, 0.0219, 0.0366])
        assert ((ratio >= 0.5) & (ratio <= 2.0)).all()
        np.testing.assert_allclose(w.drag_lin, d["drag"])
        assert 0.1 <= d["drag"] <= 0.3
        assert 1.0 <= np.linalg.norm(d["wind"]) <= 3.0 and d["wind"][2] == 0.0
        assert sc.sensors.enabled and sc.sensors.mocap.sigma_pos == d["sensor_noise"]
        assert sc.network.enabled and sc.network.neighbours.latency == d["latency"]
        assert sc.network.neighbours.loss.kind == "bernoulli" and sc.network.neighbours.loss.p == d["loss"]
        seen.append(d)
    assert seen[0]["mass"][0] != seen[1]["mass"][0] and seen[0]["latency"] != seen[1]["latency"]
    _, again = env.reset(seed=1)
    for key, value in seen[0].items():
        np.testing.assert_array_equal(again["randomized"][key], value)
    # the action map is the nominal airframe's (the policy is not told the mass): a heavier draw sinks
    env = FormationEnv("hover", {"duration": 0.5, "disturbance": []}, action_type="attitude",
                       randomize={"mass": (1.2, 1.2)})
    env.reset(seed=0)
    for _ in range(20):
        _, _, _, _, info = env.step(np.zeros((4, 4)))
    # T = m0 g on m = 1.2 m0: z'' = g (1/1.2 - 1), so z(0.2 s) = 0.5 z'' t^2
    np.testing.assert_allclose(info["pos_err"][:, 2], 0.5 * 9.8 * (1 / 1.2 - 1) * 0.2 ** 2, rtol=0.02)


def test_rotor_lag_is_drawn_on_a_rotor_airframe():
    env = FormationEnv("hover", {**SHORT, "airframe.model": "rotors", "airframe.preset": "paper"},
                       randomize={"rotor_lag": (0.01, 0.05)})
    _, info = env.reset(seed=2)
    tau = info["randomized"]["rotor_lag"]
    assert 0.01 <= tau <= 0.05 and env.episode.sc.airframe.tau_m == tau


@pytest.mark.parametrize("kwargs, match", [
    ({"randomize": {"gravity": (0, 1)}}, r"randomize.gravity: unknown quantity \(known: mass, inertia"),
    ({"randomize": {"mass": (1.2, 0.8)}}, r"randomize.mass: low > high: \[1.2, 0.8\]"),
    ({"randomize": {"mass": (0.0, 0.8)}}, r"randomize.mass: must be > 0 factor"),
    ({"randomize": {"rotor_lag": (-0.01, 0.02)}, "overrides": {"airframe.model": "rotors"}},
     r"randomize.rotor_lag: a negative lag: \[-0.01, 0.02\]"),
    ({"randomize": {"rotor_lag": (0.01, 0.02)}}, r"randomize.rotor_lag: needs airframe.model = 'rotors'"),
    ({"randomize": {"loss": (0.5, 1.5)}}, r"randomize.loss: a probability must be <= 1"),
    ({"randomize": {"drag": 0.3}}, r"randomize.drag: must be \[low, high\], got 0.3"),
    ({"randomize": {"drag": (0.1, float("nan"))}}, r"randomize.drag: must be two finite numbers"),
    ({"reset_ranges": {"pos": -0.1}}, r"reset_ranges.pos: must be a number >= 0"),
    ({"reset_ranges": {"angle": 0.1}}, r"reset_ranges.angle: unknown"),
])
def test_bad_randomisation_is_one_line(kwargs, match):
    overrides = kwargs.pop("overrides", {})
    with pytest.raises(ConfigError, match=match) as err:
        FormationEnv("hover", {**SHORT, **overrides}, **kwargs)
    assert "\n" not in str(err.value)


def test_wind_without_drag_is_one_line():
    with pytest.raises(ConfigError, match=r"randomize.wind: wind acts through drag"):
        FormationEnv("hover", SHORT, randomize={"wind": (1.0, 2.0)})
    FormationEnv("hover", {**SHORT, "airframe.drag_lin": [0.2, 0.2, 0.1]}, randomize={"wind": (1.0, 2.0)})


# -- the scenario's [randomize] table ---------------------------------------------------------

TABLE_RANGES = {"mass": (0.8, 1.2), "inertia": (0.5, 2.0), "drag": (0.1, 0.3), "wind": (1.0, 3.0),
                "sensor_noise": (0.001, 0.01), "latency": (0.002, 0.01), "loss": (0.1, 0.3)}


def _toml_file(tmp_path, ranges: dict, extra: str = "") -> str:
    body = "\n".join(f"{name} = [{lo!r}, {hi!r}]" for name, (lo, hi) in ranges.items())
    path = tmp_path / "randomized.toml"
    path.write_text(f'name = "hover"\nduration = 0.3\n[leader]\nkind = "hover"\nposition = [0.0, 0.0, 1.0]\n'
                    f'[agents]\ninit_pos = [[1.0, -1.0, 1.0], [-1.0, 1.0, 1.0], [2.0, -2.0, 1.0], [-2.0, 2.0, 1.0]]\n'
                    f'{extra}[randomize]\n{body}\n')
    return str(path)


def test_a_scenario_files_randomize_table_gives_the_episodes_of_the_argument(tmp_path):
    """Metamorphic: the same ranges as a [randomize] table in a file or as ``randomize=`` on the built-in
    hover scenario → the same draws and the same episode, bit for bit, for each seed."""
    from_table = FormationEnv(_toml_file(tmp_path, TABLE_RANGES), action_type="attitude", reset_ranges=True)
    from_arg = FormationEnv("hover", SHORT, action_type="attitude", reset_ranges=True, randomize=TABLE_RANGES)
    assert from_table.episode.randomize == from_arg.episode.randomize == TABLE_RANGES
    actions = np.random.default_rng(3).uniform(-0.3, 0.3, (10, 4, 4))
    for seed in (4, 9):
        runs = []
        for env in (from_table, from_arg):
            obs, info = env.reset(seed=seed)
            rows = [obs] + [env.step(a)[0] for a in actions]
            runs.append((np.array(rows), info["randomized"]))
        np.testing.assert_array_equal(runs[0][0], runs[1][0])
        assert runs[0][1].keys() == runs[1][1].keys() and {"mass", "latency", "wind"} <= runs[0][1].keys()
        for key in runs[0][1]:
            np.testing.assert_array_equal(runs[0][1][key], runs[1][1][key])
    assert not np.array_equal(from_arg.reset(seed=4)[1]["randomized"]["mass"],
                              from_arg.reset(seed=9)[1]["randomized"]["mass"])


def test_the_argument_replaces_the_tables_entry_of_the_same_name(tmp_path):
    env = FormationEnv(_toml_file(tmp_path, {"mass": (0.8, 1.2), "latency": (0.002, 0.01)}),
                       randomize={"mass": (1.5, 1.5)})
    assert env.episode.randomize == {"mass": (1.5, 1.5), "latency": (0.002, 0.01)}
    _, info = env.reset(seed=0)
    np.testing.assert_allclose(info["randomized"]["mass"], 1.5 * 1.4)
    assert 0.002 <= info["randomized"]["latency"] <= 0.01


def test_the_table_is_off_by_default_and_draws_nothing():
    from quavmj.config.scenario import load_scenario
    from quavmj.config.tables.randomize import Randomize

    sc = load_scenario("hover")
    assert sc.randomize == Randomize() and sc.randomize.ranges() == {}
    assert scenario_table(sc)["randomize"] == {}  # to_dict leaves the unset keys out
    _, info = FormationEnv("hover", SHORT).reset(seed=3)
    assert "randomized" not in info


@pytest.mark.parametrize("ranges, extra, match", [
    ({"mass": (1.2, 0.8)}, "", r"^randomize.mass: low > high: \[1.2, 0.8\]$"),
    ({"rotor_lag": (-0.01, 0.02)}, '[airframe]\nmodel = "rotors"\n', r"^randomize.rotor_lag: a negative lag"),
    ({"gravity": (0.0, 1.0)}, "", r"^randomize.gravity: unknown key \(known: drag, inertia"),
    ({"loss": (0.5, 1.5)}, "", r"^randomize.loss: a probability must be <= 1"),
    ({"inertia": (0.0, 1.0)}, "", r"^randomize.inertia: must be > 0 factor"),
    ({"rotor_lag": (0.01, 0.02)}, "", r"^randomize.rotor_lag: needs airframe.model = 'rotors'"),
    ({"wind": (1.0, 2.0)}, "", r"^randomize.wind: wind acts through drag"),
])
def test_a_bad_randomize_table_is_one_line_naming_the_key(tmp_path, ranges, extra, match):
    """Loading the file (as ``quavmj run`` / ``scenario check`` would) fails with the key, before any env."""
    from quavmj.config.scenario import load_scenario

    with pytest.raises(ConfigError, match=match) as err:
        load_scenario(_toml_file(tmp_path, ranges, extra))
    assert "\n" not in str(err.value)


def test_a_table_that_is_not_two_numbers_is_one_line(tmp_path):
    from quavmj.config.scenario import load_scenario

    path = tmp_path / "bad.toml"
    for body, match in (("mass = [0.8]", r"^randomize.mass: must be \[low, high\]"),
                        ("mass = 0.8", r"^randomize.mass: "), ('mass = ["a", 1.0]', r"^randomize.mass")):
        path.write_text(f"[randomize]\n{body}\n")
        with pytest.raises(ConfigError, match=match) as err:
            load_scenario(str(path))
        assert "\n" not in str(err.value)
