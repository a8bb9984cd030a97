"""The scheduling of ``tests/conftest.py``: each file or test declares its compile group with a marker,
every test gets its group (its compile group's, else its file's) in the groups' order, and each declared
group still has members.

An emptied group would not fail anything else: the cold quick set would just compile its loop on both
workers at once again.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from conftest import COMPILE_GROUPS, pytest_collection_modifyitems

TESTS = Path(__file__).resolve().parents[1]


def _declared() -> dict[str, list[str]]:
    """Compile group -> the files and tests that declare it (read from the sources, not from pytest)."""
    out: dict[str, list[str]] = {g: [] for g in COMPILE_GROUPS}
    for path in sorted(TESTS.rglob("test_*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "compile_group"
                    and node.args and isinstance(node.args[0], ast.Constant)):
                out.setdefault(node.args[0].value, []).append(f"{path.name}:{node.lineno}")
    return out


def test_every_compile_group_has_members_and_no_file_names_an_unknown_one():
    declared = _declared()
    assert sorted(declared) == sorted(COMPILE_GROUPS), f"unknown groups: {set(declared) - set(COMPILE_GROUPS)}"
    assert all(declared[g] for g in COMPILE_GROUPS), declared


class _Item:
    def __init__(self, nodeid: str, group: tuple[str, int] | None = None) -> None:
        self.nodeid, self.marks = nodeid, []
        self._group = group

    def get_closest_marker(self, name: str):
        return pytest.mark.compile_group(*self._group).mark if name == "compile_group" and self._group else None

    def add_marker(self, mark) -> None:
        self.marks.append(mark)


def test_tests_are_grouped_by_file_the_compile_groups_first():
    items = [_Item("tests/physics/test_scene.py::test_baseline_pid"),
             _Item("tests/simulation/test_lean_runs.py::test_the_paper_run_directory_is_lean"),
             _Item("tests/controllers/test_baseline_se3.py::test_follows", ("baselines-then-network-loop", 1)),
             _Item("tests/simulation/test_lean_runs.py::test_unit[network]", ("baselines-then-network-loop", 0)),
             _Item("tests/simulation/test_envelope.py::test_a", ("paper-loop-then-python-hosted", 3)),
             _Item("tests/physics/test_scene.py::test_b[a limit: < pi/2]")]  # a "/" in a parameter's id
    pytest_collection_modifyitems(None, items)
    order = [(item.nodeid.split("::")[1], [m.args[0] for m in item.marks if m.name == "xdist_group"]) for item in items]
    assert order == [("test_a", ["paper-loop-then-python-hosted"]),
                     ("test_unit[network]", ["baselines-then-network-loop"]),
                     ("test_follows", ["baselines-then-network-loop"]),
                     ("test_baseline_pid", ["test_scene.py"]),
                     ("test_the_paper_run_directory_is_lean", ["test_lean_runs.py"]),
                     ("test_b[a limit: < pi/2]", ["test_scene.py"])]


def test_an_unknown_compile_group_is_a_usage_error():
    with pytest.raises(pytest.UsageError, match="'nope' is not one of"):
        pytest_collection_modifyitems(None, [_Item("tests/x/test_x.py::test_x", ("nope", 0))])
