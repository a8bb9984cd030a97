"""Moves modules to their family subpackages and rewrites every reference to them (issue 35).

``python tools/restructure/moves.py [--apply] [--rewrite-only]``: with ``--apply`` the files are
moved with ``git mv`` and every reference in the tree is rewritten; ``--rewrite-only`` rewrites
references without moving (for a branch merged after the move: its new code still names the old
modules). Idempotent: a reference already in the new form is left alone.

References rewritten: dotted module names (imports, ``mock.patch`` targets, ``::: module`` doc
directives, ``python -m`` lines), ``from quavmj.pkg import module`` statements naming a moved module
(split into one ``from new.parent import new_name as old_name`` each, so the local name is kept),
and file paths (``quavmj/simulation/aero_stage.py``) in code, docs and configuration.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: old dotted module -> new dotted module.
MOVES: dict[str, str] = {
    # the step's stages: one family, one folder
    "quavmj.simulation.aero_stage": "quavmj.simulation.stages.aero",
    "quavmj.simulation.command_stage": "quavmj.simulation.stages.command",
    "quavmj.simulation.lag_stage": "quavmj.simulation.stages.lag",
    "quavmj.simulation.measure_stage": "quavmj.simulation.stages.measure",
    "quavmj.simulation.neighbour_stage": "quavmj.simulation.stages.neighbour",
    "quavmj.simulation.rotor_stage": "quavmj.simulation.stages.rotor",
    "quavmj.simulation.sensing_stage": "quavmj.simulation.stages.sensing",
    "quavmj.simulation.separation_stage": "quavmj.simulation.stages.separation",
    "quavmj.simulation.stages": "quavmj.simulation.stages.core",
    "quavmj.simulation.stage_switches": "quavmj.simulation.stages.switches",
    # rerun recordings
    "quavmj.outputs.recording": "quavmj.outputs.rerun.recorder",
    "quavmj.outputs.recording_batch": "quavmj.outputs.rerun.batch",
    "quavmj.outputs.recording_blueprint": "quavmj.outputs.rerun.blueprint",
    "quavmj.outputs.recording_geometry": "quavmj.outputs.rerun.geometry",
    "quavmj.outputs.recording_layout": "quavmj.outputs.rerun.layout",
    "quavmj.outputs.recording_network": "quavmj.outputs.rerun.network",
    "quavmj.outputs.recording_plots": "quavmj.outputs.rerun.plots",
    "quavmj.outputs.recording_rows": "quavmj.outputs.rerun.rows",
    "quavmj.outputs.recording_viewer": "quavmj.outputs.rerun.viewer",
    "quavmj.outputs.recording_world": "quavmj.outputs.rerun.world",
    "quavmj.outputs.recorder_thread": "quavmj.outputs.rerun.writer_thread",
    # video
    "quavmj.outputs.video": "quavmj.outputs.video.render",
    "quavmj.outputs.video_overlay": "quavmj.outputs.video.overlay",
    "quavmj.outputs.cameras": "quavmj.outputs.video.cameras",
    # a run directory: its files, its lock, reading it back
    "quavmj.outputs.files": "quavmj.outputs.rundir.files",
    "quavmj.outputs.run_lock": "quavmj.outputs.rundir.lock",
    "quavmj.outputs.run_data": "quavmj.outputs.rundir.data",
    # the paper's reproduction
    "quavmj.studies.paper_experiments": "quavmj.studies.paper.experiments",
    "quavmj.studies.reproduce": "quavmj.studies.paper.reproduce",
    "quavmj.studies.claims": "quavmj.studies.paper.claims",
    "quavmj.studies.compare": "quavmj.studies.paper.compare",
    "quavmj.outputs.figures": "quavmj.studies.paper.figures",
    # sweeps
    "quavmj.studies.sweep": "quavmj.studies.sweep.runner",
    "quavmj.studies.sweep_metrics": "quavmj.studies.sweep.metrics",
    "quavmj.studies.sweep_plan": "quavmj.studies.sweep.plan",
    "quavmj.studies.sweep_results": "quavmj.studies.sweep.results",
    "quavmj.studies.sweep_scaling": "quavmj.studies.sweep.scaling",
    "quavmj.studies.sweep_spec": "quavmj.studies.sweep.spec",
    "quavmj.studies.breaking_point": "quavmj.studies.robustness.breaking_point",
    # where runs execute: process pools, Ray, and the processes' lifetimes
    "quavmj.studies.sweep_backends": "quavmj.processes.backends",
    "quavmj.studies.worker_lifetime": "quavmj.processes.lifetime",
    "quavmj.studies.ray_reaper": "quavmj.processes.ray_reaper",
    "quavmj.stop_signals": "quavmj.processes.stop_signals",
    # benchmarks
    "quavmj.studies.benchmark": "quavmj.bench.rows",
    "quavmj.studies.plant_timing": "quavmj.bench.plant_timing",
    "quavmj.studies.env_timing": "quavmj.bench.env_timing",
    "quavmj.studies.hover_floor": "quavmj.bench.hover_floor",
    # round 2: the baselines' families, the scenario's tables, the bench helper a branch added
    "quavmj.controllers.baselines.pid": "quavmj.controllers.baselines.pid.controller",
    "quavmj.controllers.baselines.pid_kernel": "quavmj.controllers.baselines.pid.kernel",
    "quavmj.controllers.baselines.pid_params": "quavmj.controllers.baselines.pid.params",
    "quavmj.controllers.baselines.se3": "quavmj.controllers.baselines.se3.controller",
    "quavmj.controllers.baselines.se3_kernel": "quavmj.controllers.baselines.se3.kernel",
    "quavmj.controllers.baselines.se3_params": "quavmj.controllers.baselines.se3.params",
    "quavmj.config.controller_specs": "quavmj.config.tables.controller",
    "quavmj.config.disturbance_specs": "quavmj.config.tables.disturbance",
    "quavmj.config.sensing_specs": "quavmj.config.tables.sensing",
    "quavmj.config.randomize_specs": "quavmj.config.tables.randomize",
    "quavmj.studies.bench.cold": "quavmj.bench.cold",
    "quavmj.envs.action_controller": "quavmj.envs.actions.controller",
    "quavmj.envs.action_types": "quavmj.envs.actions.types",
    "quavmj.envs.inner_loops": "quavmj.envs.actions.inner_loops",
}

#: Text files whose references are rewritten (besides *.py).
TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".yml", ".yaml", ".cfg", ".ini", ".json", ""}
SKIP_DIRS = {".git", ".venv", "node_modules", "site", "runs", "results", "__pycache__", "build", "dist"}  # results: as measured


def _path(mod: str) -> str:
    """The file of a dotted module name (quavmj.controllers lives in controllers/, quavmj.experiments in experiments/)."""
    for pkg, folder in (("quavmj.controllers", "controllers"), ("quavmj.experiments", "experiments")):
        if mod == pkg or mod.startswith(pkg + "."):
            mod = folder + mod[len(pkg):]
    return mod.replace(".", "/") + ".py"


def _children(old: str) -> set[str]:
    """Names directly under ``old`` once it is a package (so ``old.child`` is not rewritten again)."""
    return {n[len(old) + 1:].split(".")[0] for n in MOVES.values() if n.startswith(old + ".")}


#: The moves this invocation rewrites: ``--apply`` the ones whose source is still there (a move made once is
#: not made again: its old name may be a package's now), ``--rewrite-only`` all but the self-packaged ones.
ACTIVE: dict[str, str] = dict(MOVES)


def _pattern(sep: str, suffix: str = "") -> re.Pattern[str]:
    alts = []
    for old in sorted(ACTIVE, key=len, reverse=True):
        esc = re.escape(_path(old)) if sep == "/" else re.escape(old.replace(".", sep)) + re.escape(suffix)
        kids = _children(old)
        names = "(?:" + "|".join(map(re.escape, sorted(kids))) + r")\b"
        # ``old.child`` and ``from old import child`` already name the new package
        guard = f"(?!{re.escape(sep)}{names})(?!\\s+import\\s+{names})" if kids else ""
        alts.append(f"(?<![\\w.]){esc}(?![\\w]){guard}" if not suffix else f"(?<![\\w.]){esc}")
    return re.compile("|".join(f"({a})" for a in alts))


def _build(active: dict[str, str]) -> None:
    global ACTIVE, _ORDER, _DOTTED, _PATHS
    ACTIVE = active
    _ORDER = sorted(ACTIVE, key=len, reverse=True)
    _DOTTED = _pattern(".")
    _PATHS = _pattern("/", ".py")


_build(dict(MOVES))


def _sub_dotted(m: re.Match[str]) -> str:
    return ACTIVE[_ORDER[m.lastindex - 1]]


def _sub_path(m: re.Match[str]) -> str:
    return _path(ACTIVE[_ORDER[m.lastindex - 1]])


def _rewrite_from_imports(text: str) -> str:
    """``from quavmj.x import a, moved_b`` -> keep ``a``; ``moved_b`` on its own line, as ``moved_b``."""
    try:
        tree = ast.parse(text)
    except SyntaxError:
        return text
    lines = text.splitlines(keepends=True)
    edits = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom) or not node.module or node.level:
            continue
        moved = [a for a in node.names if f"{node.module}.{a.name}" in ACTIVE]
        if not moved:
            continue
        indent = re.match(r"\s*", lines[node.lineno - 1]).group(0)
        kept = [a for a in node.names if a not in moved]
        out = []
        if kept:
            names = ", ".join(a.name + (f" as {a.asname}" if a.asname else "") for a in kept)
            out.append(f"{indent}from {node.module} import {names}\n")
        for a in moved:
            new = ACTIVE[f"{node.module}.{a.name}"]
            parent, _, leaf = new.rpartition(".")
            local = a.asname or a.name
            out.append(f"{indent}from {parent} import {leaf}" + (f" as {local}" if local != leaf else "") + "\n")
        edits.append((node.lineno - 1, node.end_lineno, "".join(out)))
    for start, end, new in sorted(edits, reverse=True):
        lines[start:end] = [new]
    return "".join(lines)


#: Old modules that are now packages of their own name: after the move a bare reference to them names the
#: package, so ``--rewrite-only`` leaves them alone (a stale ``from quavmj.simulation.stages import read_state``
#: is found by tests/package/test_layering.py's "every import resolves").
SELF_PACKAGED = frozenset(old for old, new in MOVES.items() if new.rpartition(".")[0] == old)


def rewrite(text: str, is_py: bool) -> str:
    if is_py:
        text = _rewrite_from_imports(text)
    text = _PATHS.sub(_sub_path, text)
    return _DOTTED.sub(_sub_dotted, text)


def tracked_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    files = []
    for line in out.splitlines():
        p = ROOT / line
        if (p.suffix in TEXT_SUFFIXES and p.is_file() and not set(p.relative_to(ROOT).parts) & SKIP_DIRS
                and p.parent != Path(__file__).resolve().parent):  # never these tools' own tables
            files.append(p)
    return files


def move() -> None:
    for old, new in sorted(MOVES.items(), key=lambda kv: len(kv[0]), reverse=True):
        src, dst = ROOT / _path(old), ROOT / _path(new)
        if not src.exists():
            continue
        if src.with_suffix("") == dst.parent:
            # a module becoming the package of its own name: move it aside first
            tmp = src.with_name(src.stem + "__moving.py")
            subprocess.run(["git", "mv", str(src), str(tmp)], cwd=ROOT, check=True)
            src = tmp
        dst.parent.mkdir(parents=True, exist_ok=True)
        init = dst.parent / "__init__.py"
        if not init.exists():
            init.write_text(f'"""{dst.parent.name}: see the modules of this folder."""\n')
            subprocess.run(["git", "add", str(init)], cwd=ROOT, check=True)
        subprocess.run(["git", "mv", str(src), str(dst)], cwd=ROOT, check=True)


def main(argv: list[str]) -> int:
    if "--apply" in argv:
        _build({old: new for old, new in MOVES.items() if (ROOT / _path(old)).exists()})
        move()
    elif "--rewrite-only" in argv:
        _build({old: new for old, new in MOVES.items() if old not in SELF_PACKAGED})
    if "--apply" in argv or "--rewrite-only" in argv:
        changed = 0
        for p in tracked_files():
            try:
                text = p.read_text()
            except (UnicodeDecodeError, FileNotFoundError):
                continue
            new = rewrite(text, p.suffix == ".py")
            if new != text:
                p.write_text(new)
                changed += 1
        print(f"rewrote {changed} files")
        return 0
    for old, new in MOVES.items():
        print(f"{_path(old):45s} -> {_path(new)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
