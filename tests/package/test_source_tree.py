"""Python started in the repository's root imports ``./quavmj`` (the current directory comes first
on ``sys.path``), whatever is installed: its ``quavmj.controllers``, ``quavmj.experiments`` and
``quavmj.assets`` must then come from the checkout's own folders, as an install maps them
(quavmj/__init__.py extends ``__path__``). And a failing subprocess is reported by its own error."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: Run from the root with every meta-path finder of an editable install removed: what a plain
#: `pip install .` leaves, where nothing but ./quavmj answers to the name.
NO_EDITABLE = (
    "import sys\n"
    "sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in (getattr(f, '__module__', '') + type(f).__module__).lower()]\n"
    "sys.path_hooks[:] = [h for h in sys.path_hooks if 'editable' not in getattr(h, '__module__', '').lower()]\n"
    "sys.path_importer_cache.clear()\n"
)


def _python(code: str, cwd: Path = ROOT, exe: str = sys.executable, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([exe, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout,
                          check=False)


def test_the_wheel_lists_every_package_folder():
    """A package folder missing from pyproject's ``packages`` is left out of a plain install (the
    realizable controllers were, and `import quavmj.controllers.formation` failed from the wheel)."""
    import tomllib

    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    dirs = {name: ROOT / path for name, path in tool["package-dir"].items()}
    folders = {".".join((name, *init.parent.relative_to(top).parts))
               for name, top in dirs.items() for init in top.rglob("__init__.py")}
    assert folders <= set(tool["packages"]), f"not in pyproject's packages: {sorted(folders - set(tool['packages']))}"


def test_the_mapped_packages_come_from_the_checkout_in_its_root():
    proc = _python(NO_EDITABLE + (
        "import importlib.resources as r, quavmj, quavmj.controllers, quavmj.experiments\n"
        "import quavmj.controllers.interface, quavmj.controllers.baselines.se3.controller\n"
        "print(quavmj.__file__); print(quavmj.controllers.__file__); print(quavmj.experiments.__file__)\n"
        "print(r.files('quavmj.assets') / 'quadrotor.xml'); print((r.files('quavmj.experiments') / 'paper.toml').is_file())\n"))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines == [str(ROOT / "quavmj" / "__init__.py"), str(ROOT / "controllers" / "__init__.py"),
                     str(ROOT / "experiments" / "__init__.py"), str(ROOT / "assets" / "quadrotor.xml"), "True"]


def test_a_copy_without_the_checkout_around_it_is_left_alone(tmp_path):
    """An installed copy (no pyproject.toml naming quavmj beside it) gets no extra path."""
    shutil.copytree(ROOT / "quavmj", tmp_path / "quavmj", ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "controllers").mkdir()
    (tmp_path / "controllers" / "__init__.py").write_text("")
    proc = _python(NO_EDITABLE + "import quavmj; print(list(quavmj.__path__))", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str([str(tmp_path / "quavmj")])


def test_a_failing_subprocess_is_its_own_one_line(monkeypatch, capsys, tmp_path):
    """A child process failing inside a command (bench's start-up child): the CLI's one line
    carries the child's own error, not 'returned non-zero exit status 1'."""
    from quavmj.cli import entry, errors, view

    monkeypatch.setenv("TMPDIR", str(tmp_path))

    def child_fails(args):
        subprocess.run([sys.executable, "-c", "import quavmj_no_such_module"], check=True, capture_output=True)

    monkeypatch.setattr(view, "cmd_view", child_fails)
    assert entry.main(["view", str(tmp_path)]) == errors.EXIT_FAILED
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"quavmj: internal error: CalledProcessError: a subprocess ({Path(sys.executable).name} -c …) "
                               "exited 1: ModuleNotFoundError: No module named 'quavmj_no_such_module'"), lines
    assert errors.one_line(subprocess.CalledProcessError(2, "tool")).endswith("exited 2 (no message on stderr)")


@pytest.mark.slow  # builds a wheel (pip fetches the build backend) and compiles the bench's loops
def test_the_readme_example_and_bench_run_from_the_root_of_a_plain_install(tmp_path):
    """`pip install .` (not editable) into a fresh venv, then the README's Python example and
    `quavmj bench --quick` from the repository's root."""
    import re

    dist = tmp_path / "dist"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(ROOT)],
                           capture_output=True, text=True, timeout=900, check=False)
    assert build.returncode == 0, build.stderr[-3000:]
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=False)
    site = next((env_dir / "lib").glob("python*/site-packages"))
    # the dependencies: this interpreter's (no second copy of mujoco, numba, rerun to download)
    deps = [p for p in sys.path if p.endswith("site-packages") and "__editable__" not in p]
    (site / "_deps.pth").write_text("\n".join(deps) + "\n")
    wheel = next(dist.glob("quavmj-*.whl"))
    inst = subprocess.run([sys.executable, "-m", "pip", "--python", str(env_dir / "bin" / "python"), "install", "--no-deps",
                           "-q", str(wheel)], capture_output=True, text=True, timeout=600, check=False)
    assert inst.returncode == 0, inst.stderr[-3000:]
    py = str(env_dir / "bin" / "python")
    where = _python("import quavmj, quavmj.controllers; print(quavmj.controllers.__file__)", cwd=tmp_path, exe=py)
    assert where.returncode == 0 and str(site) in where.stdout, where.stderr
    readme = (ROOT / "README.md").read_text()
    (code,) = re.findall(r"^```python\n(.*?)^```", readme, flags=re.DOTALL | re.MULTILINE)
    ex = _python(code, exe=py, timeout=900)
    assert ex.returncode == 0 and ex.stdout.startswith("ok "), ex.stderr[-3000:]
    # `quavmj bench --quick` from the root: its start-up row is the child process that died there
    # ("internal error: CalledProcessError"); the rows after it time loops that need no new evidence
    # here (the whole command took over 30 min on two cores shared with seven other jobs).
    bench = subprocess.Popen([str(env_dir / "bin" / "quavmj"), "bench", "--quick"], cwd=ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    lines = []
    try:
        for line in bench.stdout:
            lines.append(line)
            if line.startswith("start-up N=4"):
                break
    finally:
        bench.kill()
        bench.wait()
        err = bench.stderr.read()
        bench.stdout.close()
        bench.stderr.close()
    assert lines and lines[-1].startswith("start-up N=4 (import "), "".join(lines)[-2000:] + err[-2000:]
    assert "internal error" not in err, err
