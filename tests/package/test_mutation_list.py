"""The mutation run's list stays applicable (tools/mutation/, docs/development.md): every planted
bug's original snippet occurs exactly once in its file, and its tests exist. Cheap: it reads files
and runs nothing, so a refactoring that moves a line makes this fail instead of the list rotting."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _runner():
    spec = importlib.util.spec_from_file_location("mutation_run", ROOT / "tools" / "mutation" / "run.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_every_mutant_applies_exactly_once_and_names_existing_tests():
    run = _runner()
    mutants = run.load()
    assert run.problems(mutants, ROOT) == []
    assert len(mutants) >= 40
    areas = {m.file.split("/")[0] if m.file.startswith("controllers") else "/".join(m.file.split("/")[:2])
             for m in mutants}
    assert {"controllers", "quavmj/physics", "quavmj/simulation", "quavmj/config"} <= areas
    assert any(m.file == "quavmj/outputs/rundir/files.py" for m in mutants)


def test_a_snippet_that_no_longer_matches_is_reported(tmp_path):
    run = _runner()
    m = run.Mutant("x", "f.py", "a = 1", "a = 2", ("t.py",), "")
    (tmp_path / "f.py").write_text("a = 1\na = 1\n")
    (tmp_path / "t.py").write_text("")
    assert run.problems([m], tmp_path) == ["x: the original snippet occurs 2 times in f.py (must be exactly once)"]
    (tmp_path / "f.py").write_text("b = 1\n")
    assert "occurs 0 times" in run.problems([m], tmp_path)[0]
