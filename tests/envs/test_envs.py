"""The gymnasium and PettingZoo environments (issue 19): API checkers, seeds, consistency with the runner,
termination reasons, spaces, bad input. Needs the ``rl`` extra; skips, saying so, without it."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium", reason="the environments need the rl extra: pip install -e '.[rl]'")
pytest.importorskip("pettingzoo", reason="the environments need the rl extra: pip install -e '.[rl]'")

import quavmj  # noqa: E402
import quavmj.envs  # noqa: E402  (registers quavmj/Formation-v0 and quavmj/Hover-v0)
from quavmj.config.schema import ConfigError  # noqa: E402
from quavmj.envs import FormationEnv, FormationParallelEnv  # noqa: E402
from quavmj.simulation.compose import build_controller  # noqa: E402

SHORT = {"duration": 1.0}
#: A scenario with seeded randomness (Dryden turbulence through drag): seeds must change it.
GUSTY = {"duration": 0.5, "disturbance": [{"kind": "dryden", "sigma": [2.0, 2.0, 1.0]}],
         "airframe.drag_lin": [0.3, 0.3, 0.3], "airframe.drag_quad": [0.0, 0.0, 0.0]}


def hover_action(env: FormationEnv) -> np.ndarray:
    ep = env.episode
    cmd = np.zeros((ep.n, 4))
    cmd[:, 0] = ep.run.w.mass * ep.sc.physics.gravity
    return ep.actions.normalise(cmd)


def fly_controller(env: FormationEnv, steps: int | None = None):
    """The paper's controller as the policy: its command, mapped into the action space, every step."""
    env.reset()
    ep = env.episode
    ctrl = build_controller(ep.sc)
    h = ep.sc.physics.timestep
    ctrl.reset(0.0, env.controller_observation(), env.airframe(), h)
    thrust, torque = np.zeros(ep.n), np.zeros((ep.n, 3))
    k, out = 0, []
    while not ep.done and (steps is None or k < steps):
        ctrl.step(ep.k, ep.k * h, env.controller_observation(), thrust, torque)
        out.append(env.step(env.episode.actions.normalise(np.c_[thrust, torque])))
        k += 1
    return out


def test_gymnasium_make_and_check_env():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("quavmj/Formation-v0", overrides=SHORT)
    assert env.unwrapped.episode.sc.name == "paper"
    check_env(env.unwrapped)
    hover = gymnasium.make("quavmj/Hover-v0", overrides=SHORT)
    obs, _ = hover.reset(seed=1)
    assert hover.unwrapped.episode.sc.name == "hover" and hover.observation_space.contains(obs)
    n = 4
    assert env.observation_space.shape == (n, 26 + 6 * (n - 1)) and env.action_space.shape == (n, 4)
    assert env.observation_space.dtype == np.float64 and env.action_space.dtype == np.float64


def test_render_mode_rgb_array_returns_frames():
    env = FormationEnv("paper", SHORT, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    env.step(hover_action(env))
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not one flat colour
    env.close()


def test_controller_as_policy_reproduces_the_runner_bit_for_bit():
    """2 s of the paper run at a 1 ms control period: physical actions bit for bit, normalised to 1e-12."""
    ref = quavmj.run("paper", overrides={"duration": 2.0, "output.log_every": 1})
    for units, tol in (("physical", 0.0), ("normalised", 1e-12)):
        env = FormationEnv("paper", {"duration": 2.0}, control_period=0.001, action_units=units)
        outs = fly_controller(env)
        obs, _, terminated, truncated, info = zip(*outs)
        assert len(outs) == 2000 and truncated[-1] and not any(terminated)
        log = env.episode.run.w
        for name in ("pos", "vel", "quat", "omega"):
            got, want = getattr(log, f"log_{name}")[:2000], ref.series[name]
            if tol == 0.0:
                assert np.array_equal(got, want), name
            elif name in ("pos", "vel", "quat"):
                np.testing.assert_allclose(got, want, rtol=0, atol=tol, err_msg=name)
        # the spaces contain every observation of the episode (2000 steps)
        assert all(env.observation_space.contains(o) for o in obs)
        # info carries the runner's logged quantities of the step
        np.testing.assert_allclose(info[-1]["pos"], ref.series["pos"][-1], rtol=0, atol=tol)


def test_control_period_holds_the_action_over_its_physics_steps():
    env = FormationEnv("paper", SHORT, control_period=0.01)
    env.reset()
    _, _, _, _, info = env.step(hover_action(env))
    assert info["step"] == 10 and info["t"] == pytest.approx(0.01)
    assert env.episode.K == 10
    np.testing.assert_allclose(env.episode.run.w.log_thrust[:10], 1.4 * 9.8)


def test_same_seed_same_episode_and_different_seeds_different_disturbances():
    def episode(seed):
        env = FormationEnv("paper", GUSTY, terminate_on_violation=False)
        env.reset(seed=seed)
        a = hover_action(env)
        rows = [env.step(a)[4]["dist_true_p"] for _ in range(20)]
        return env, np.array(rows)

    env1, d1 = episode(7)
    env2, d2 = episode(7)
    _, d3 = episode(8)
    assert env1.episode.sc.seed == 7
    np.testing.assert_array_equal(d1, d2)
    assert np.abs(d1 - d3).max() > 1e-3  # another seed, other gusts
    # reset() without a seed after a seeded one draws a new seed, reproducibly
    env1.reset()
    env2.reset()
    assert env1.episode.sc.seed == env2.episode.sc.seed != 7


def test_seeded_episodes_match_the_runners_disturbance_draws():
    env = FormationEnv("paper", GUSTY, terminate_on_violation=False, control_period=0.001)
    env.reset(seed=3)
    a = hover_action(env)
    for _ in range(200):
        env.step(a)
    # the runner, flying its own controller, draws the same gusts for seed 3: the wind of the chunk
    from quavmj.config.scenario import load_scenario
    from quavmj.simulation.prepared import chunk_inputs, prepare

    r = prepare(load_scenario("paper", {**GUSTY, "seed": 3}), None, None)
    w = env.episode.run.w
    assert int(w.chunk_first[0]) == 0
    np.testing.assert_array_equal(chunk_inputs(r, 0, 200).wind, w.chunk_wind[:200])
    assert np.abs(w.chunk_wind[:200]).max() > 0.1


def test_random_policy_terminates_on_a_constraint_violation():
    env = FormationEnv("paper", {"duration": 5.0})
    env.action_space.seed(0)
    env.reset(seed=0)
    for _ in range(500):
        obs, r, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        if terminated or truncated:
            break
    assert terminated and info["termination"] == "constraint", info.get("message")
    margins = obs[:, -4:]
    assert (margins < 0).any()
    i, g = np.argwhere(margins < 0)[0]
    assert f"agent {i} group {('p1', 'p2', 'att1', 'att2')[g]}" in info["message"]
    assert r < -10 + 1e-9  # the termination penalty
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())


def test_random_policy_without_constraint_termination_diverges_with_the_right_reason():
    env = FormationEnv("paper", {"duration": 20.0}, terminate_on_violation=False, collision_distance=0.0)
    env.action_space.seed(1)
    env.reset(seed=0)
    for _ in range(2000):
        obs, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)  # the diverged last observation too (clipped)
        if terminated or truncated:
            break
    assert terminated and info["termination"] == "diverged" and "left the plausibility envelope" in info["message"]


def test_collision_terminates():
    # two agents' references 0.3 m apart: the hover action keeps them there, closer than 2 x 0.3 m
    offsets = [[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [4.0, 0.0, 0.0], [6.0, 0.0, 0.0]]
    env = FormationEnv("hover", {"duration": 1.0, "agents.offsets": offsets, "agents.init_pos": offsets,
                                 "graph.kind": "chain", "disturbance": []}, terminate_on_violation=False)
    env.reset()
    _, _, terminated, _, info = env.step(hover_action(env))
    assert terminated and info["termination"] == "collision"


def test_reward_is_the_agents_mean_of_the_documented_terms():
    from quavmj.envs.reward import RewardWeights, reward

    env = FormationEnv("paper", SHORT, reward_weights={"tracking": 2.0, "effort": 0.5})
    env.reset()
    a = hover_action(env)
    obs, r, _, _, info = env.step(a)
    w = RewardWeights(tracking=2.0, effort=0.5)
    want = reward(info["pos_err"], obs[:, 3:6], info["margins"], a, False, w)
    assert r == pytest.approx(float(want.mean()))
    e, v = info["pos_err"], obs[:, 3:6]
    by_hand = -(2.0 * (e**2).sum(1) + 0.1 * (v**2).sum(1) + 0.5 * (a**2).sum(1)
                + 10.0 * np.maximum(0, -info["margins"]).sum(1))
    np.testing.assert_allclose(want, by_hand)
    with pytest.raises(ValueError, match="reward.tracking"):
        RewardWeights(tracking=-1.0)


def test_out_of_space_actions_are_clipped_and_counted_non_finite_is_an_error():
    env = FormationEnv("paper", SHORT, terminate_on_violation=False)
    env.reset()
    a = hover_action(env)
    big = a.copy()
    big[2, 1] = 5.0
    _, _, _, _, info = env.step(big)
    assert info["clipped_actions"] == 1
    assert env.episode.ctrl.torque_command[2, 0] == 100.0  # clipped to the limit, not 500 N m
    bad = a.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="action: agent 3: non-finite"):
        env.step(bad)
    with pytest.raises(ValueError, match=r"expected shape \(4, 4\)"):
        env.step(a[:2])


@pytest.mark.parametrize("kwargs, overrides, match", [
    ({}, {"controller.kind": "se3"}, "controller.kind: 'se3': in an environment the policy is the controller"),
    ({"control_period": 0.0015}, {}, "control_period: 0.0015 s is not a multiple of the physics step"),
    ({"control_period": -1.0}, {}, "control_period: must be a number > 0"),
    ({"action_units": "volts"}, {}, "action_units: must be 'normalised' or 'physical'"),
    ({}, {"output.record": True}, "output.record: an environment writes no run directory"),
    ({"camera": "side", "render_mode": "rgb_array"}, {}, "camera 'side': unknown"),
    ({"width": 0, "render_mode": "rgb_array"}, {}, "width: must be a whole number of pixels > 0"),
])
def test_a_scenario_or_setting_the_environment_cannot_serve_is_one_line(kwargs, overrides, match):
    with pytest.raises((ConfigError, ValueError)) as err:
        FormationEnv("paper", {**SHORT, **overrides}, **kwargs)
    assert match in str(err.value) and "\n" not in str(err.value)


def test_rotor_airframe_actions_are_the_four_rotor_thrusts():
    env = FormationEnv("hover", {"duration": 0.2, "airframe.model": "rotors", "airframe.preset": "cf2"})
    assert env.episode.commands == "rotors"
    f_max = env.episode.base.airframe.rotors().f_max
    env.reset()
    hover = env.episode.actions.normalise(np.full((4, 4), 0.027 * 9.8 / 4))
    for _ in range(5):
        _, _, terminated, _, info = env.step(hover)
    assert not terminated, info.get("message")
    np.testing.assert_allclose(env.episode.ctrl.command, 0.027 * 9.8 / 4)
    assert env.action_space.contains(np.ones((4, 4))) and env.episode.actions.half[0, 0] == pytest.approx(f_max / 2)


@pytest.mark.slow  # a pipeline variant of its own (the network stage in the environment's span)
def test_neighbours_are_observed_as_received_over_the_network():
    """50 ms neighbour latency: agent 3 (paper graph: hears 1 and 2) sees their states of 50 steps ago,
    and nothing of agent 0, which it does not listen to."""
    env = FormationEnv("paper", {"duration": 0.5, "network.enabled": True, "network.neighbours.latency": 0.05})
    obs, _ = env.reset()
    for _ in range(20):  # 200 physics steps
        obs, _, terminated, _, info = env.step(hover_action(env))
    assert not terminated, info.get("message")
    ep = env.episode
    k, w, chi = ep.k, ep.run.w, ep.run.w.offsets
    block = obs[3, 22:22 + 6 * 3].reshape(3, 6)  # after 22 numbers of its own: agent 3's others: 0, 1, 2
    np.testing.assert_array_equal(block[0], 0.0)
    for slot, j in ((1, 1), (2, 2)):
        sent = w.log_pos[k - 50, j]  # the state j broadcast at step k - 50 (log row = state before mj_step)
        np.testing.assert_allclose(block[slot, :3], (sent - w.obs_pos[3]) - (chi[j] - chi[3]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(block[slot, 3:], w.log_vel[k - 50, j] - w.obs_vel[3], rtol=0, atol=1e-12)
    exact = FormationEnv("paper", {"duration": 0.5})  # without the network: every other agent, now
    obs0, _ = exact.reset()
    np.testing.assert_allclose(obs0[3, 22:25], (exact.episode.run.w.obs_pos[0] - exact.episode.run.w.obs_pos[3])
                               - (chi[0] - chi[3]), atol=1e-12)


# ---------------------------------------------------------------------------------------------- PettingZoo


def make_parallel():
    return FormationParallelEnv("paper", SHORT)


def test_parallel_api_and_seed_tests():
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    parallel_api_test(make_parallel(), num_cycles=200)
    parallel_seed_test(make_parallel, num_cycles=50)


def test_parallel_env_is_the_formation_env_per_agent():
    par, single = FormationParallelEnv("paper", SHORT), FormationEnv("paper", SHORT)
    obs_p, _ = par.reset(seed=4)
    obs_s, _ = single.reset(seed=4)
    assert par.agents == ["quad_0", "quad_1", "quad_2", "quad_3"]
    a = hover_action(single)
    for _ in range(3):
        obs_p, rew_p, term, trunc, infos = par.step({f"quad_{i}": a[i] for i in range(4)})
        obs_s, rew_s, *_ = single.step(a)
    for i in range(4):
        np.testing.assert_array_equal(obs_p[f"quad_{i}"], obs_s[i])
        assert par.observation_space(f"quad_{i}").contains(obs_p[f"quad_{i}"])
        np.testing.assert_array_equal(infos[f"quad_{i}"]["pos"], single.episode.run.w.log_pos[29][i])
    assert np.mean([rew_p[a] for a in par.agents]) == pytest.approx(rew_s)
    with pytest.raises(ValueError, match="actions: no action for agent quad_3"):
        par.step({f"quad_{i}": a[i] for i in range(3)})
    with pytest.raises(ValueError, match="actions: agent quad_1: non-finite"):
        par.step({**{f"quad_{i}": a[i] for i in range(4)}, "quad_1": np.array([0.0, np.inf, 0.0, 0.0])})


def test_the_documented_examples_run():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "environments.md").read_text()
    first, second = re.findall(r"```python\n(.*?)```", text, flags=re.S)[:2]
    scope: dict = {}
    exec(compile(first.replace('"duration": 10.0', '"duration": 0.5'), "docs/environments.md", "exec"), scope)  # noqa: S102
    assert isinstance(scope["reward"], float) and scope["env"].unwrapped.episode.k == 10
    assert set(scope["obs"]) == set(scope["par"].agents) == {f"quad_{i}" for i in range(4)}
    exec(compile(second, "docs/environments.md", "exec"), scope)  # noqa: S102
    drawn = scope["info"]["randomized"]
    assert scope["hover"].unwrapped.episode.action_type == "attitude"
    assert {"mass", "drag", "wind", "init_pos_err"} <= set(drawn)
