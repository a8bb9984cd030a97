"""The scheduling table of ``tests/conftest.py`` (``COMPILE_GROUPS``) names tests that exist.

A stale name would not fail anything else: the group would just lose the test, and the cold quick
set would again compile a loop on both workers at once.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from conftest import COMPILE_GROUPS, pytest_collection_modifyitems

HERE = Path(__file__).parent


def _functions(file: str) -> set[str]:
    tree = ast.parse((HERE / file).read_text())
    return {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}


@pytest.mark.parametrize("name", [n for names in COMPILE_GROUPS.values() for n in names])
def test_each_grouped_name_is_a_test_of_its_file(name):
    file, _, function = name.partition("::")
    assert (HERE / file).is_file(), f"{name}: no such test file"
    tests = {f for f in _functions(file) if f.startswith("test_")}
    if function:
        assert function in tests, f"{name}: {file} has no test {function!r}"
    else:
        assert tests, f"{name}: {file} has no tests"


class _Item:
    def __init__(self, nodeid: str) -> None:
        self.nodeid, self.marks = nodeid, []

    def add_marker(self, mark) -> None:
        self.marks.append(mark)


def test_grouped_tests_get_their_mark_and_the_others_none():
    items = [_Item("tests/test_baseline_pid.py::test_follows_a_circle"),
             _Item("tests/test_lean_runs.py::test_every_number_of_a_summary_has_a_unit[network]"),
             _Item("tests/test_lean_runs.py::test_the_paper_run_directory_is_lean"),
             _Item("tests/test_scene.py::test_baseline_pid")]
    pytest_collection_modifyitems(None, items)
    groups = [[m.args[0] for m in item.marks if m.name == "xdist_group"] for item in items]
    assert groups == [["baseline-harnesses"], ["formation-loops"], [], []]
