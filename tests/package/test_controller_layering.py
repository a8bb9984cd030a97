"""The layering rules of the architecture, checked on the sources and at run time.

* ``controllers/`` imports neither mujoco nor dm_control nor any testbed module;
* ``quavmj.physics`` never imports ``quavmj.controllers`` (only the simulation layer composes them);
* ``quavmj.config`` and ``quavmj.physics`` never import the layers above them.
"""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

_SCRIPT = """
import sys
import quavmj.controllers as c
from quavmj.controllers import FormationController, FormationParams, Observation
import quavmj.controllers.formation
bad = [m for m in sys.modules if m == "mujoco" or m.startswith("mujoco.")
       or m.startswith("dm_control") or m.startswith(("quavmj.physics", "quavmj.simulation",
       "quavmj.config", "quavmj.outputs", "quavmj.studies"))]
print(",".join(bad))
"""


def _imports(path: Path) -> set[str]:
    """Absolute module names a file imports (``from a.b import c`` gives ``a.b`` and ``a.b.c``)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def _violations(folder: Path, forbidden: tuple[str, ...]) -> list[str]:
    return [f"{p.relative_to(ROOT)} imports {m}" for p in sorted(folder.rglob("*.py"))
            for m in sorted(_imports(p)) if m.startswith(forbidden)]


def test_controllers_import_neither_mujoco_nor_physics():
    out = subprocess.run([sys.executable, "-c", _SCRIPT], check=True, capture_output=True,
                         text=True, timeout=300).stdout.strip()
    assert out == "", out


def test_controller_sources_import_only_numerics_and_themselves():
    forbidden = ("mujoco", "dm_control", "quavmj.physics", "quavmj.simulation", "quavmj.config",
                 "quavmj.outputs", "quavmj.studies", "quavmj.cli", "rerun")
    assert _violations(ROOT / "controllers", forbidden) == []


def test_physics_never_imports_controllers_or_the_layers_above():
    above = ("quavmj.controllers", "quavmj.simulation", "quavmj.outputs", "quavmj.studies", "quavmj.cli")
    assert _violations(ROOT / "quavmj" / "physics", above) == []


def test_configuration_never_imports_the_layers_above():
    assert _violations(ROOT / "quavmj" / "config", ("quavmj.simulation", "quavmj.outputs",
                                                    "quavmj.studies", "quavmj.cli")) == []


def test_the_rule_checker_sees_a_forbidden_import(tmp_path):
    """The checks can fail: a file importing the controllers is reported."""
    (tmp_path / "bad.py").write_text("from quavmj.controllers.formation import formation_step\n")
    global ROOT
    saved, ROOT = ROOT, tmp_path
    try:
        assert _violations(tmp_path, ("quavmj.controllers",)) == [
            "bad.py imports quavmj.controllers.formation",
            "bad.py imports quavmj.controllers.formation.formation_step"]
    finally:
        ROOT = saved
