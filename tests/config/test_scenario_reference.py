"""The scenario key reference: generated from the dataclasses, complete, in docs/scenario.md, and
the shipped example scenarios run."""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import pytest

import quavmj
from quavmj.cli import main
from quavmj.config import reference
from quavmj.config.controller_kinds import BUILTIN
from quavmj.config.scenario import load_scenario, scenario_table
from quavmj.config.schema import Array, key
from quavmj.config.tables.disturbance import DisturbanceSpec
from quavmj.physics.leader import LeaderSpec

REPO = Path(__file__).resolve().parents[2]
REGENERATE = "quavmj scenario keys --update"


def test_the_docs_hold_the_generated_reference():
    assert reference.readme_block(REPO / reference.PAGE) == reference.markdown(), (
        f"{reference.PAGE}'s scenario keys are out of date: run `{REGENERATE}` from the repository root")


def test_the_cli_prints_the_same_reference(capsys):
    assert main(["scenario", "keys"]) == 0
    assert capsys.readouterr().out == reference.markdown()


def test_every_key_has_a_meaning():
    missing = [r.path for r in reference.rows() if r.doc == reference.UNDOCUMENTED]
    assert not missing, (f"no unit/meaning for {missing}: give the field a quavmj.config.schema.key(...) "
                         f"(controllers' classes: quavmj/config/key_docs.py), then run `{REGENERATE}`")


def _paths(table, prefix=""):
    for name, value in table.items():
        path = f"{prefix}.{name}" if prefix else name
        if isinstance(value, dict):
            yield from _paths(value, path)
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            yield path
            for item in value:
                yield from _paths(item, f"{path}[]")
        else:
            yield path


@pytest.mark.parametrize("overrides", [{}, {"leader": {"kind": "circle"}, "controller.kind": "se3"},
                                        {"disturbance": [{"kind": "dryden"}, {"kind": "strong"}],
                                         "airframe.drag_lin": [0.1, 0.1, 0.1]}])
def test_every_key_of_a_resolved_scenario_is_in_the_reference(overrides):
    """Whatever a resolved scenario.toml holds, for a few kinds, the reference lists."""
    listed = {r.path for r in reference.rows()}
    written = set(_paths(scenario_table(load_scenario("paper", overrides))))
    assert written - listed == set()


def test_the_kinds_are_the_unions_members():
    kinds = reference.kinds()
    assert kinds["leader.kind"] == [typing.get_type_hints(c)["kind"].__args__[0] for c in typing.get_args(LeaderSpec)]
    assert kinds["disturbance[].kind"] == [typing.get_type_hints(c)["kind"].__args__[0]
                                           for c in typing.get_args(DisturbanceSpec)]
    assert kinds["controller.kind"] == ["formation", *BUILTIN]
    assert kinds["graph.kind"] == ["paper", "chain", "tree", "custom"]


@dataclasses.dataclass(frozen=True)
class Link:
    latency: float = key(0.01, unit="s", doc="one-way delay")
    loss: float = 0.0


@dataclasses.dataclass(frozen=True)
class Network:
    enabled: bool = key(False, doc="on or off")
    neighbours: Link = dataclasses.field(default_factory=Link)
    gains: Array = key((1.0, 2.0), shape="(2,)", doc="two gains")


def test_a_table_added_to_the_tree_appears_without_a_change_to_the_generator():
    """What the other sections of the tree will add (sensors, network): walked generically."""
    got = {r.path: r for r in reference.rows(Network, "network")}
    assert list(got) == ["network.enabled", "network.neighbours.latency", "network.neighbours.loss", "network.gains"]
    assert (got["network.neighbours.latency"].unit, got["network.neighbours.latency"].default) == ("s", "0.01")
    assert got["network.neighbours.loss"].doc == reference.UNDOCUMENTED  # the completeness test names it
    assert (got["network.gains"].type, got["network.gains"].default) == ("array (2,)", "[1.0, 2.0]")


def test_update_readme_rewrites_only_the_block(tmp_path):
    readme = tmp_path / "scenario.md"
    readme.write_text(f"# x\n\n{reference.BEGIN}\nstale\n{reference.END}\n\nafter\n")
    assert reference.update_readme(readme) is True
    assert reference.readme_block(readme) == reference.markdown()
    assert readme.read_text().startswith("# x\n\n") and readme.read_text().endswith("\n\nafter\n")
    assert reference.update_readme(readme) is False


@pytest.mark.parametrize("name", ["paper", "circle6_wind", "chain8_strong"])
def test_each_example_scenario_loads_and_runs(name):
    path = REPO / "experiments" / f"{name}.toml"
    sc = load_scenario(path)
    res = quavmj.run(path, overrides={"duration": 0.2})
    assert res.status == "ok", res.message
    assert res.series["pos"].shape == (20, sc.n, 3)  # every 10th step logged
    if name == "circle6_wind":
        assert sc.n == 6 and sc.leader.kind == "circle"
        assert {d.kind for d in sc.disturbance} == {"constant_wind", "dryden"}
    if name == "chain8_strong":
        assert sc.n == 8 and sc.graph.kind == "chain" and sc.disturbance[0].kind == "strong"


def test_a_parameter_class_documents_its_keys_from_its_attributes_section():
    """The baselines' rows carry a unit and a meaning read from their Params docstrings (they read
    "see ...SE3Params" before); an interval in brackets is not taken for a unit."""

    @dataclasses.dataclass(frozen=True)
    class P:
        """Gains.

        Attributes:
            kp: position gain k_p [1/s²], per world axis.
            w: weight w ∈ [0, 1] of the consensus error; 0 = leader
                following. More text.
            bare: no unit here.

        Notes:
            kp: not an attribute.
        """

        kp: float = 1.0
        w: float = 0.0
        bare: float = 0.0
        missing: float = 0.0

    got = {r.path: r for r in reference.rows(P, "controller")}
    assert (got["controller.kp"].unit, got["controller.kp"].doc) == ("1/s²", "position gain k_p, per world axis")
    assert (got["controller.w"].unit, got["controller.w"].doc) == ("", "weight w ∈ [0, 1] of the consensus error; 0 = leader following")
    assert (got["controller.bare"].unit, got["controller.bare"].doc) == ("", "no unit here")
    assert got["controller.missing"].doc == reference.UNDOCUMENTED
    baselines = [r for r in reference.rows() if r.kind in ("se3", "pid")]
    assert baselines and not [r.path for r in baselines if r.doc.startswith("see ") or r.doc == reference.UNDOCUMENTED]
    assert {r.path: r.unit for r in baselines if r.kind == "se3"}["controller.omega_x"] == "rad/s"
