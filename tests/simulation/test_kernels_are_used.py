"""Every compiled kernel of the package is called by the package (issue 21): a kernel only tests
call is code the runner never runs, and a test of it guards nothing (``consensus_axis`` was one:
planted bugs in it survived because no run used it). Delete such a kernel, or call it."""

from __future__ import annotations

import ast
import re
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SOURCES = sorted(p for folder in ("controllers", "quavmj") for p in (ROOT / folder).rglob("*.py"))


def _is_kernel(node: ast.FunctionDef) -> bool:
    for dec in node.decorator_list:
        target = dec.func if isinstance(dec, ast.Call) else dec
        name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
        if name in ("njit", "jit", "cfunc"):
            return True
    return False


def test_every_compiled_kernel_is_referenced_outside_its_definition():
    text = {p: p.read_text() for p in SOURCES}
    words = Counter(w for s in text.values() for w in re.findall(r"\w+", s))  # names, also inside strings
    unused = []
    for path, source in text.items():
        for node in ast.parse(source).body:
            if not (isinstance(node, ast.FunctionDef) and _is_kernel(node)):
                continue
            uses = words[node.name] - 1 - source.count(f'"{node.name}"')  # its def line, its __all__ entry
            if uses <= 0:
                unused.append(f"{path.relative_to(ROOT)}:{node.name}")
    assert len(SOURCES) > 50 and not unused, unused
