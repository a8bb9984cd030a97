"""An error's hint, followed literally, flies what the user asked for: six agents with the paper's
disturbance get a sinusoids table that disturbs them (a bare kind = "sinusoids" flies none), and
the paper graph's error names the tree graph the shipped six-agent example uses."""

from __future__ import annotations

import re
import tomllib

import numpy as np
import pytest

from quavmj.config.scenario import load_scenario
from quavmj.config.schema import ConfigError
from quavmj.simulation.compose import build_disturbance, build_graph

HEXAGON = [[2.0, 0.0, 0.0], [1.0, 1.732, 0.0], [-1.0, 1.732, 0.0], [-2.0, 0.0, 0.0], [-1.0, -1.732, 0.0],
           [1.0, -1.732, 0.0]]
SIX = {"agents.n": 6, "agents.offsets": HEXAGON, "leader": {"kind": "circle", "radius": 2.0}, "graph.kind": "tree"}


def _hint(message: str) -> dict:
    table = re.search(r"use (\{.*?\})", message).group(1)
    return tomllib.loads(f"d = {table}")["d"]


def test_six_agents_with_the_paper_disturbance_get_a_hint_that_disturbs_them():
    sc = load_scenario("paper", SIX)
    with pytest.raises(ConfigError) as err:
        build_disturbance(sc)
    hint = _hint(str(err.value))
    # the paper's table (controllers/README.md §3), averaged over QUAV 1-4 by hand, per axis
    assert hint["a1"] == pytest.approx([(0.3 + 1.2 + 1.2 + 1.1) / 4, (1.2 + 1.3 + 1.1 + 1.3) / 4, (1.3 + 1.1 + 1.2 + 1.2) / 4])
    followed = load_scenario("paper", {**SIX, "disturbance": [hint]})
    d1, d2 = build_disturbance(followed).time_series(np.linspace(0.0, 20.0, 2001))
    assert d1.shape == (2001, 6, 3) and np.abs(d1).max(axis=0).min() > 0.5 and np.abs(d2).max(axis=0).min() > 0.5
    bare = load_scenario("paper", {**SIX, "disturbance": [{"kind": "sinusoids"}]})
    assert np.abs(build_disturbance(bare).time_series(np.linspace(0.0, 20.0, 201))[0]).max() == 0.0  # why the hint says more


def test_the_paper_graph_error_names_the_tree_and_following_it_loads():
    sc = load_scenario("paper", {**SIX, "graph.kind": "paper", "disturbance": []})
    with pytest.raises(ConfigError, match='use "tree"') as err:
        build_graph(sc)
    assert str(err.value).startswith("graph.kind: ")
    assert build_graph(load_scenario("paper", {**SIX, "disturbance": []})) is not None


def test_the_resolved_scenario_holds_the_ideal_airframes_limits_and_repeats():
    """scenario.toml holds every value the run used, the ideal airframe's clip limits included
    (left at their defaults they were omitted), and reading it back gives the same file."""
    from quavmj.config.scenario import dump_scenario, parse_scenario, scenario_hash
    from quavmj.physics.scene_config import THRUST_MAX, TORQUE_MAX

    text = dump_scenario(load_scenario("paper"))
    air = tomllib.loads(text)["airframe"]
    assert air["thrust_max"] == THRUST_MAX == 48.0 and air["torque_max"] == list(TORQUE_MAX) == [100.0] * 3
    again = parse_scenario(tomllib.loads(text))
    assert dump_scenario(again) == text and again.airframe.limits() == load_scenario("paper").airframe.limits()
    assert again == load_scenario("paper") and scenario_hash(again) == scenario_hash(load_scenario("paper"))
    mine = tomllib.loads(dump_scenario(load_scenario("paper", {"airframe.thrust_max": 30.0})))["airframe"]
    assert mine["thrust_max"] == 30.0
    rotors = tomllib.loads(dump_scenario(load_scenario("paper", {"airframe.model": "rotors", "controller.kind": "se3"})))
    assert "thrust_max" not in rotors["airframe"]  # set by the rotors, and refused in the file
