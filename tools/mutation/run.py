"""The mutation run: plant each bug of ``mutants.toml`` in a copy of the repository, run its tests.

``python tools/mutation/run.py [--only ID ...] [--table FILE] [--mutants FILE]`` (from the
repository root, in the test environment). For each mutant, one at a time: its ``original`` snippet is replaced by its
``replacement`` in a copy of the repository, the mutant's ``tests`` run there (``pytest -x``, the
quick set's markers), and the mutant is *caught* if they fail, *survived* if they pass. The
result is printed per mutant as it finishes and written as a Markdown table.

Why a scripted list and not mutmut / cosmic-ray: the kernels are numba functions inlined into one
generated loop, so a mutant must invalidate the compiled-kernel cache (a tool that patches one
module in place would run stale machine code), and a whole-repository copy per mutant is what
those tools cost most in. Here one copy at a fixed path is reused: a mutant is applied and the
file restored (the same bytes and mtime, so the unmutated kernels stay cached). One run per
``--work`` folder at a time.

The compiled-kernel cache of the copy is quavmj's own choice (``quavmj/cache.py``: a folder keyed
on the sources of every module that imports numba) under a private ``XDG_CACHE_HOME``: a mutant in
such a module compiles its kernels afresh (correct, and minutes), a mutant elsewhere reuses the
unmutated copy's folder. A mutant marked ``jit = false`` runs with ``NUMBA_DISABLE_JIT=1`` (its
tests call the kernels as Python functions: seconds). Folders of mutated sources are removed
after each mutant.

Each ``original`` must occur exactly once in its file: the run refuses to start otherwise (so the
list cannot silently rot when the code changes); ``tests/package/test_mutation_list.py`` checks the same
in the quick set.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
MUTANTS = HERE / "mutants.toml"
IGNORE = shutil.ignore_patterns(".git", ".venv", "__pycache__", ".pytest_cache", "runs", "*.egg-info", "build", "dist")


@dataclass(frozen=True)
class Mutant:
    id: str
    file: str
    original: str | tuple[str, ...]  # several snippets: edits of one bug applied together (a moved line)
    replacement: str | tuple[str, ...]
    tests: tuple[str, ...]
    description: str
    jit: bool = True  # False: the tests run with NUMBA_DISABLE_JIT=1
    equivalent: str = ""  # why a survivor is harmless (then it is expected to survive)


@dataclass
class Outcome:
    mutant: Mutant
    status: str  # caught | survived | timeout | error
    seconds: float
    detail: str = ""


def load(path: Path = MUTANTS) -> list[Mutant]:
    """The mutants of ``path`` (a ``[[mutant]]`` array of tables); ids must be unique."""
    raw = tomllib.loads(path.read_text())["mutant"]
    mutants = [Mutant(**{**m, "tests": tuple(m["tests"]), **{k: tuple(m[k]) for k in ("original", "replacement")
                                                              if isinstance(m[k], list)}}) for m in raw]
    ids = [m.id for m in mutants]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise SystemExit(f"{path}: duplicate mutant ids {dup}")
    return mutants


def problems(mutants: list[Mutant], root: Path = REPO) -> list[str]:
    """Why some mutants cannot be applied to ``root``: a file or test missing, a snippet that does
    not occur exactly once, a replacement equal to the original. Empty: all apply."""
    out = []
    for m in mutants:
        path = root / m.file
        if not path.is_file():
            out.append(f"{m.id}: no file {m.file}")
            continue
        originals, replacements = _edits(m)
        if len(originals) != len(replacements):
            out.append(f"{m.id}: {len(originals)} original snippets, {len(replacements)} replacements")
        text = path.read_text()
        for original in originals:
            count = text.count(original)
            if count != 1:
                out.append(f"{m.id}: the original snippet occurs {count} times in {m.file} (must be exactly once)")
        if originals == replacements:
            out.append(f"{m.id}: the replacement is the original")
        for t in m.tests:
            if not (root / t.split("::")[0]).is_file():
                out.append(f"{m.id}: no test file {t.split('::')[0]}")
        if not m.tests:
            out.append(f"{m.id}: no tests")
    return out


def _edits(m: Mutant) -> tuple[tuple[str, ...], tuple[str, ...]]:
    as_tuple = lambda x: (x,) if isinstance(x, str) else tuple(x)  # noqa: E731
    return as_tuple(m.original), as_tuple(m.replacement)


def apply(m: Mutant, text: str) -> str:
    """``text`` with the mutant's edits; ValueError if a snippet does not occur exactly once."""
    spans = []
    for original, replacement in zip(*_edits(m)):  # located in the unmutated text, applied back to front
        if text.count(original) != 1:
            raise ValueError(f"{m.id}: the original snippet does not occur exactly once")
        start = text.index(original)
        spans.append((start, start + len(original), replacement))
    for start, end, replacement in sorted(spans, reverse=True):
        text = text[:start] + replacement + text[end:]
    return text


def _digest_dir(tree: Path) -> str:
    """The name of the compiled-kernel folder quavmj picks for the unmutated ``tree``."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("_mutation_tree_cache", tree / "quavmj" / "cache.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    version = re.search(r'__version__ = "([^"]+)"', (tree / "quavmj" / "__init__.py").read_text()).group(1)
    return f"numba-{module._source_digest(version)}"


def _env(work: Path, jit: bool) -> dict[str, str]:
    """The environment of a mutant's tests: quavmj imported from the copy (``site/sitecustomize.py``,
    in every process the tests start too), a private kernel cache, the JIT off if asked."""
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}
    path = [str(HERE / "site"), *filter(None, [env.get("PYTHONPATH")])]
    env.update(XDG_CACHE_HOME=str(work / "cache"), MUJOCO_GL=env.get("MUJOCO_GL", "egl"), PYTHONHASHSEED="0",
               PYTHONPATH=os.pathsep.join(path), QUAVMJ_MUTATION_ROOT=str(work / "tree"))
    if not jit:
        env["NUMBA_DISABLE_JIT"] = "1"
    return env


def _pytest(tree: Path, work: Path, tests: tuple[str, ...], jit: bool, timeout: float) -> tuple[str, float, str]:
    """Run ``tests`` in ``tree``: ``(status, seconds, detail)``, status ``pass``/``fail``/``timeout``/``error``."""
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-m", "not slow", *tests]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=tree, env=_env(work, jit), capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0, f"no result in {timeout:.0f} s"
    dt = time.perf_counter() - t0
    out = proc.stdout + proc.stderr
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", out, re.M)
    if proc.returncode == 0:
        return "pass", dt, ""
    if proc.returncode == 1:
        return "fail", dt, failed[0] if failed else "failed"
    last = [ln for ln in out.strip().splitlines() if ln.strip()][-3:]
    return "error", dt, f"pytest exit {proc.returncode}: " + " | ".join(last)


def prepare(work: Path) -> Path:
    """A fresh copy of the repository at ``work/tree`` (mtimes kept: see the module docstring)."""
    tree = work / "tree"
    if tree.exists():
        shutil.rmtree(tree)
    shutil.copytree(REPO, tree, ignore=IGNORE, copy_function=shutil.copy2, symlinks=True)
    return tree


def _prune(work: Path, keep: str) -> None:
    for folder in (work / "cache" / "quavmj").glob("numba-*"):
        if folder.name != keep:
            shutil.rmtree(folder, ignore_errors=True)


def run_one(m: Mutant, tree: Path, work: Path, keep: str, timeout: float) -> Outcome:
    path = tree / m.file
    before, stat = path.read_bytes(), path.stat()
    try:
        path.write_text(apply(m, before.decode()))
    except ValueError as err:
        return Outcome(m, "error", 0.0, str(err))
    try:
        status, dt, detail = _pytest(tree, work, m.tests, m.jit, timeout)
    finally:  # the copy's own bytes and mtime: the unmutated kernels stay cached, whatever the checkout does meanwhile
        path.write_bytes(before)
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
        _prune(work, keep)
    status = {"fail": "caught", "pass": "survived"}.get(status, status)
    return Outcome(m, status, dt, detail)


def table(outcomes: list[Outcome], wall: float) -> str:
    caught = sum(o.status in ("caught", "timeout") for o in outcomes)
    survived = [o for o in outcomes if o.status == "survived"]
    errors = [o for o in outcomes if o.status == "error"]
    rate = 100.0 * caught / max(1, len(outcomes) - len(errors))
    lines = [f"{len(outcomes)} mutants: {caught} caught, {len(survived)} survived "
             f"({sum(bool(o.mutant.equivalent) for o in survived)} of them listed as equivalent), "
             f"{len(errors)} errors; kill rate {rate:.1f} %; wall time {wall / 60:.1f} min", "",
             "| id | file | status | s | jit | detail / why equivalent |", "|---|---|---|---:|---|---|"]
    for o in outcomes:
        why = o.detail or o.mutant.equivalent
        lines.append(f"| {o.mutant.id} | {o.mutant.file} | {o.status} | {o.seconds:.0f} | "
                     f"{'yes' if o.mutant.jit else 'off'} | {why.replace('|', '/')} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", metavar="ID", help="run these mutants only")
    ap.add_argument("--mutants", type=Path, default=MUTANTS,
                    help="the list of mutants (default: mutants.toml beside this script), e.g. a fresh set to measure")
    ap.add_argument("--jit", choices=("on", "off"), help="run only the mutants whose tests run with the JIT on / off")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--check", action="store_true", help="check that every mutant applies, and exit")
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / f"quavmj-mutation-{os.getuid()}",
                    help="working folder: the copy (tree/) and its kernel cache (cache/)")
    ap.add_argument("--table", type=Path, help="write the result table here (default WORK/results.md)")
    ap.add_argument("--timeout", type=float, default=1200.0, help="seconds per mutant (a timeout counts as caught)")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip running each mutant's tests on the unmutated copy first")
    args = ap.parse_args(argv)

    mutants = load(args.mutants)
    bad = problems(mutants)
    if bad:
        print("mutants.toml does not apply to this repository:", *bad, sep="\n  ", file=sys.stderr)
        return 2
    if args.only:
        unknown = set(args.only) - {m.id for m in mutants}
        if unknown:
            print(f"unknown mutant ids: {sorted(unknown)}", file=sys.stderr)
            return 2
        mutants = [m for m in mutants if m.id in args.only]
    if args.jit:
        mutants = [m for m in mutants if m.jit == (args.jit == "on")]
    if args.list or args.check:
        for m in mutants:
            print(f"{m.id:28s} {m.file:40s} {'jit' if m.jit else 'nojit'}  {m.description}")
        print(f"{len(mutants)} mutants apply")
        return 0

    t0 = time.perf_counter()
    args.work.mkdir(parents=True, exist_ok=True)
    tree = prepare(args.work)
    keep = _digest_dir(tree)
    where = subprocess.run([sys.executable, "-c", "import quavmj.controllers as c; print(c.__file__)"], cwd=tree,
                           env=_env(args.work, True), capture_output=True, text=True).stdout.strip()
    if not Path(where).resolve().is_relative_to(tree.resolve()):
        print(f"the copy's tests would import quavmj from {where or '?'}, not from {tree}", file=sys.stderr)
        return 2
    if not args.no_baseline:  # tests that fail unmutated would count every mutant as caught
        groups = sorted({(m.tests, m.jit) for m in mutants})
        for tests, jit in groups:
            status, dt, detail = _pytest(tree, args.work, tests, jit, args.timeout)
            print(f"baseline {'jit' if jit else 'nojit'} {' '.join(tests)}: {status} ({dt:.0f} s) {detail}", flush=True)
            if status != "pass":
                print("the unmutated copy fails these tests: fix that first", file=sys.stderr)
                return 2
    outcomes = []
    for i, m in enumerate(mutants, 1):
        o = run_one(m, tree, args.work, keep, args.timeout)
        outcomes.append(o)
        mark = (" (listed as equivalent)" if o.status == "survived" and m.equivalent else
                " (listed as equivalent: is it?)" if m.equivalent else "")
        print(f"[{i}/{len(mutants)}] {m.id}: {o.status}{mark} ({o.seconds:.0f} s) {o.detail}", flush=True)
    wall = time.perf_counter() - t0
    text = table(outcomes, wall)
    out = args.table or args.work / "results.md"
    out.write_text(text)
    print(text.splitlines()[0])
    print(f"table: {out}")
    unexpected = [o for o in outcomes if o.status == "error" or (o.status == "survived" and not o.mutant.equivalent)]
    return 1 if unexpected else 0


if __name__ == "__main__":
    sys.exit(main())
