"""Scenario files: schema, defaults, round trip, and a one-line error naming the key path."""

from __future__ import annotations

import math
import tomllib

import pytest

from quavmj.config.scenario import dump_scenario, load_scenario, parse_scenario, read_toml, scenario_hash
from quavmj.config.schema import ConfigError


def test_paper_defaults_follow_the_spec():
    sc = load_scenario("paper")
    assert (sc.n, sc.steps, sc.physics.timestep, sc.physics.integrator) == (4, 40_000, 0.001, "RK4")
    assert sc.agents.offsets[1] == (-1.0, 1.0, 0.0)
    assert sc.controller.observer_p.gamma == (1.0, 3.0, 1.5)  # correction #14 (controllers/README.md §13), not the paper's (1, 1, 1.5)
    assert sc.controller.trigger_p.mode == sc.controller.trigger_att.mode == "aetm"
    assert sc.constraints.attitude.upper.const[0] == pytest.approx(math.pi / 6)


def test_resolved_file_round_trips_exactly():
    sc = load_scenario("paper", {"controller.trigger": "fixed", "seed": 7, "controller.filters.eta_p": 0.015})
    again = parse_scenario(tomllib.loads(dump_scenario(sc)))
    assert again == sc
    assert scenario_hash(again) == scenario_hash(sc)
    assert scenario_hash(load_scenario("paper")) != scenario_hash(sc)


def test_shipped_paper_file_is_the_builtin():
    from quavmj.config.scenario import paper_file

    assert parse_scenario(read_toml(paper_file())) == load_scenario("paper")


def test_shortcuts_fold_into_both_loops():
    sc = load_scenario("paper", {"controller.observer": "eso", "controller.init": "cold"})
    assert sc.controller.observer is None and sc.controller.init is None
    assert sc.controller.observer_p.mode == sc.controller.observer_att.mode == "fixed"
    assert sc.controller.observer_p.init == sc.controller.observer_att.init == "cold"


@pytest.mark.parametrize(
    "overrides, path",
    [
        ({"physics.timestepp": 0.001}, "physics.timestepp: unknown key"),
        ({"physics.timestep": "fast"}, "physics.timestep: expected a number"),
        ({"physics.timestep": -0.001}, "physics.timestep: must be > 0"),
        ({"duration": 1.0005}, "duration: 1.0005 s is not a multiple"),
        ({"physics.integrator": "RK45"}, "physics.integrator: expected one of"),
        ({"airframe.mass": 0.0}, "airframe.mass: must be > 0"),
        ({"airframe.inertia": [0.02, -0.02, 0.03]}, "airframe.inertia: must be > 0"),
        ({"agents.mass": [1.4, 1.4, -1.0, 1.4]}, "agents.mass[2]: must be > 0"),
        ({"agents.n": 3}, "agents.offsets: expected one value per agent, shape [3, 3]"),
        ({"agents.init_pos": [[0, 0, 0]] * 5}, "agents.init_pos: expected shape [4, 3]"),
        ({"leader.kind": "spiral"}, "leader.kind: expected one of"),
        ({"leader.radius": 2.0}, "leader.radius: unknown key"),
        ({"output.log_every": 0}, "output.log_every: must be >= 1"),
        ({"controller.trigger": "sometimes"}, "controller.trigger: expected one of"),
        ({"controller.position.k1": True}, "controller.position.k1"),
    ],
)
def test_bad_values_name_their_key(overrides, path):
    with pytest.raises(ConfigError) as err:
        load_scenario("paper", overrides)
    assert str(err.value).startswith(path), str(err.value)
    assert "\n" not in str(err.value)


def test_malformed_toml_names_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = = 4\n")
    with pytest.raises(ConfigError, match="bad.toml: malformed TOML"):
        load_scenario(bad)


def test_unknown_builtin():
    with pytest.raises(ConfigError, match=r"no such file or built-in: 'nosuch' \(built-ins: paper, hover\)$"):
        load_scenario("nosuch")


def test_a_mistyped_builtin_lists_the_builtins_and_the_closest():
    with pytest.raises(ConfigError, match=r"'papr' \(built-ins: paper, hover; did you mean 'paper'\?\)$"):
        load_scenario("papr")
    with pytest.raises(ConfigError, match=r"'hovr' \(built-ins: paper, hover; did you mean 'hover'\?\)$"):
        load_scenario("hovr")


def test_leader_kinds_are_expression_free_and_differentiated():
    import numpy as np

    from quavmj.physics.leader import evaluate

    t = np.linspace(0.0, 10.0, 2001)
    for table in ({"kind": "paper"}, {"kind": "hover"}, {"kind": "line"},
                  {"kind": "circle", "radius": 2.0, "omega": 0.7, "climb": 0.1},
                  {"kind": "parametric", "const": [0, 0, 1], "terms": [{"amp": [1, 0, 0.5], "freq": 2.0}]}):
        sc = load_scenario("paper", {"leader": table})
        pos, vel = evaluate(sc.leader, t)
        # the analytic derivative is the numerical one
        assert np.allclose(np.gradient(pos, t, axis=0)[1:-1], vel[1:-1], atol=2e-4), table
    pos, _ = evaluate(load_scenario("paper").leader, np.array([0.0, 4.0]))
    assert np.allclose(pos, [[0.0, 0.5, 0.0], [0.5, 0.0, 0.4]])


def test_steps_is_the_nearest_whole_number_of_physics_steps():
    """0.3 / 0.001 and 0.7 / 0.001 are 299.99999999999994 and 699.9999999999999 in floating point:
    a run of 0.3 s at 1 ms is 300 steps, not 299 (flooring drops the last step)."""
    for duration, steps in ((0.3, 300), (0.7, 700), (40.0, 40000), (0.001, 1)):
        assert load_scenario("paper", {"duration": duration}).steps == steps, duration
