"""An import of a quavmj module inside a function defers a load, or it is not there (issue 35).

The package imports its own modules at module level; one inside a function is there only to keep a start-up
light (the CLI imports one command's module, ``import quavmj`` loads no numpy) or to reach an optional extra.
Such an import is justified by what it defers: a module that is already loaded when the importing module is
imported defers nothing, and belongs at the top. Checked by importing each module in a fresh process.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys

import pytest
from test_layering import MODULES, imports

_LOADED = "import importlib, json, sys; importlib.import_module(sys.argv[1]); print(json.dumps(sorted(sys.modules)))"


def _targets(found) -> set[str]:
    """The modules an import list names: ``m.name`` when that is a module of its own, else ``m``."""
    out = set()
    for target, _, names in found:
        subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in MODULES]
        out.update(subs or [target])
    return out


def function_level_imports(path) -> set[str]:
    """The quavmj modules a file imports only inside functions (or under ``if``: anything below module level)."""
    top = [(t, line, names) for t, line, names in imports(path) if line in _top_lines(path)]
    return _targets(imports(path)) - _targets(top)


def _top_lines(path) -> set[int]:
    return {node.lineno for node in ast.parse(path.read_text()).body if isinstance(node, (ast.Import, ast.ImportFrom))}


CASES = sorted((mod, sorted(t)) for mod, path in MODULES.items() if not mod.startswith("quavmj.experiments")
               for t in [function_level_imports(path) - {mod}] if t)


@pytest.mark.slow  # a fresh process per module (~80)
@pytest.mark.parametrize(("module", "deferred"), CASES, ids=[m for m, _ in CASES])
def test_a_function_level_import_defers_a_load(module, deferred):
    proc = subprocess.run([sys.executable, "-c", _LOADED, module], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr.strip().splitlines()[-1:]
    loaded = set(json.loads(proc.stdout.strip().splitlines()[-1]))
    assert sorted(set(deferred) & loaded) == [], f"{module} imports these inside functions, but they are loaded with it"
