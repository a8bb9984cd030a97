"""The scheduling of ``tests/conftest.py``: its table (``COMPILE_GROUPS``) names tests that exist, and
every test gets its group (its file's, or the table's) in the table's order.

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
    file, _, function = name.partition("::")  # "file.py" alone: the whole file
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


def test_tests_are_grouped_by_file_the_tables_groups_first():
    items = [_Item("tests/test_scene.py::test_baseline_pid"),
             _Item("tests/test_lean_runs.py::test_the_paper_run_directory_is_lean"),
             _Item("tests/test_baseline_se3.py::test_follows_a_1m_circle_at_half_rad_per_s"),
             _Item("tests/test_lean_runs.py::test_every_number_of_a_summary_has_a_unit[network]"),
             _Item("tests/test_scene.py::test_b[a limit: < pi/2]")]  # a "/" in a parameter's id
    pytest_collection_modifyitems(None, items)
    order = [(item.nodeid.split("::")[1], [m.args[0] for m in item.marks if m.name == "xdist_group"]) for item in items]
    assert order == [("test_follows_a_1m_circle_at_half_rad_per_s", ["baselines-then-network-loop"]),
                     ("test_every_number_of_a_summary_has_a_unit[network]", ["baselines-then-network-loop"]),
                     ("test_baseline_pid", ["test_scene.py"]),
                     ("test_the_paper_run_directory_is_lean", ["test_lean_runs.py"]),
                     ("test_b[a limit: < pi/2]", ["test_scene.py"])]
