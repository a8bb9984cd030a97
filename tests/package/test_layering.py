"""The layering table (``quavmj/layers.py``) holds for every module of the package, and no module imports
another in a cycle or takes another module's private names.

Every import counts: module level, inside functions and under ``TYPE_CHECKING`` (a cycle hidden in a
function still ties two modules together). Test code is not part of the package and is not checked.
"""

from __future__ import annotations

import ast
from pathlib import Path

from quavmj.layers import LAYERS, layer_of

ROOT = Path(__file__).resolve().parents[2]
#: Where the package's modules live: the testbed, and the folders installed as quavmj.controllers / .experiments.
SOURCES = ("quavmj", "controllers", "experiments")


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[0] != "quavmj":
        parts.insert(0, "quavmj")
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def package_modules(root: Path = ROOT) -> dict[str, Path]:
    return {module_name(p, root): p for top in SOURCES if (root / top).is_dir() for p in sorted((root / top).rglob("*.py"))}


def imports(path: Path) -> list[tuple[str, int, tuple[str, ...]]]:
    """``(module, line, names)`` of every absolute quavmj import of a file, wherever it stands."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno, ()) for a in node.names if a.name.startswith("quavmj")]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and node.module.startswith("quavmj"):
            out.append((node.module, node.lineno, tuple(a.name for a in node.names)))
    return out


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def layer_violations(modules: dict[str, Path]) -> list[str]:
    out = []
    for mod, path in modules.items():
        if mod in ("quavmj", "quavmj.layers"):
            continue
        own = layer_of(mod)
        if own is None:
            out.append(f"{mod}: in no layer of quavmj/layers.py")
            continue
        for target, line, _ in imports(path):
            if target == "quavmj":
                continue  # the root's lazy public names and __version__
            theirs = layer_of(target)
            if theirs is None:
                out.append(f"{mod}:{line} imports {target}, which is in no layer")
            elif theirs[1] != own[1] and theirs[0] >= own[0]:
                out.append(f"{mod}:{line} ({own[1]}, layer {own[0]}) imports {target} ({theirs[1]}, layer {theirs[0]})")
    return out


def graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the package modules it imports (``from a import b``: the module ``a.b`` if there is one)."""
    g: dict[str, set[str]] = {}
    for mod, path in modules.items():
        deps = set()
        for target, _, names in imports(path):
            for name in [f"{target}.{n}" for n in names] or [target]:
                r = _resolve(name, modules)
                if r is not None and r not in (mod, "quavmj"):
                    deps.add(r)
        g[mod] = deps
    return g


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in g:
        if root in index:
            continue
        work = [(root, iter(sorted(g[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(g.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def private_reaches(modules: dict[str, Path]) -> list[str]:
    return [f"{mod}:{line} takes {target}.{n}" for mod, path in modules.items()
            for target, line, names in imports(path) for n in names
            if n.startswith("_") and not n.startswith("__") and _resolve(target, modules) != mod]


MODULES = package_modules()


def test_every_import_goes_down_the_layer_table():
    assert layer_violations(MODULES) == []


def test_no_module_imports_another_in_a_cycle():
    assert cycles(graph(MODULES)) == []


def test_no_module_takes_another_modules_private_names():
    assert private_reaches(MODULES) == []


def unresolved(modules: dict[str, Path]) -> list[str]:
    """``from quavmj.x import name`` where ``name`` is neither an attribute nor a submodule of ``quavmj.x``:
    an import inside a function fails only when that function runs (a moved name, a typo)."""
    import importlib.util

    out = []
    for mod, path in modules.items():
        for target, line, names in imports(path):
            try:
                found = importlib.import_module(target)
            except ImportError as err:
                out.append(f"{mod}:{line} imports {target}: {err}")
                continue
            for n in names:
                if n != "*" and not hasattr(found, n) and importlib.util.find_spec(f"{target}.{n}") is None:
                    out.append(f"{mod}:{line} imports {n} from {target}, which has no such name")
    return out


def test_every_import_of_the_package_resolves():
    assert unresolved(MODULES) == []


def test_a_moved_name_is_reported(tmp_path):
    mods = _tree(tmp_path, {"quavmj/cli/x.py": "def f():\n    from quavmj.cli import progress_bar\n"})
    assert unresolved(mods) == ["quavmj.cli.x:2 imports progress_bar from quavmj.cli, which has no such name"]


def test_every_layer_names_a_real_package_or_module():
    names = set(MODULES)
    missing = [u for layer in LAYERS for u in layer if u not in names]
    assert missing == []


def test_physics_and_the_controllers_sit_where_the_brief_puts_them():
    """Physics never imports controllers' callers; controllers import nothing of the testbed."""
    assert layer_of("quavmj.controllers.formation")[0] < layer_of("quavmj.physics.scene")[0]
    assert layer_of("quavmj.physics.scene")[0] < layer_of("quavmj.simulation.runner")[0]


# ---- the checks can fail --------------------------------------------------------------------


def _tree(tmp_path: Path, files: dict[str, str]) -> dict[str, Path]:
    for rel, text in files.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return package_modules(tmp_path)


def test_an_upward_import_is_reported(tmp_path):
    mods = _tree(tmp_path, {"quavmj/physics/bad.py": "def f():\n    from quavmj.simulation.runner import run\n",
                            "quavmj/simulation/runner.py": "run = 1\n"})
    low, high = layer_of("quavmj.physics")[0], layer_of("quavmj.simulation")[0]
    assert layer_violations(mods) == [f"quavmj.physics.bad:2 (quavmj.physics, layer {low}) imports "
                                      f"quavmj.simulation.runner (quavmj.simulation, layer {high})"]


def test_a_cycle_through_a_function_level_import_is_found(tmp_path):
    mods = _tree(tmp_path, {"quavmj/studies/sweep/a.py": "from quavmj.studies.sweep import b\n",
                            "quavmj/studies/sweep/b.py": "def f():\n    from quavmj.studies.sweep.c import x\n",
                            "quavmj/studies/sweep/c.py": "from quavmj.studies.sweep.a import y\n"})
    assert cycles(graph(mods)) == [["quavmj.studies.sweep.a", "quavmj.studies.sweep.b", "quavmj.studies.sweep.c"]]


def test_a_private_name_taken_from_another_module_is_reported(tmp_path):
    mods = _tree(tmp_path, {"quavmj/config/a.py": "_secret = 1\n",
                            "quavmj/config/b.py": "from quavmj.config.a import _secret\n"})
    assert private_reaches(mods) == ["quavmj.config.b:1 takes quavmj.config.a._secret"]


def test_the_table_imports_nothing_of_the_package():
    assert imports(MODULES["quavmj.layers"]) == []
