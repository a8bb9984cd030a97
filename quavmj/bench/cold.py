"""``quavmj bench --cold``: what a new user waits for numba, case by case, on a fresh cache.

Each case runs in a fresh Python process whose kernel cache is an empty directory (its own
``XDG_CACHE_HOME``), so nothing compiled before counts: ``paper`` is the first ``quavmj run paper``
(start to first step; the run is 10 ms long). The ``realism`` cases share one cache, fresh when the
first of them starts, in the order of :data:`REALISM_CASES`: the first realism run (``sensors``)
compiles what the realism stages need, each further one shows what one more combination of stages
costs after it. ``study`` runs the quick robustness study (``--study``, minutes) on a fresh cache and
reports its wall time; run it twice (``--study --repeat-warm``) for the warm time it is compared with.

Per case: ``compile_s`` (the run's own figure, ``summary.json``: every compile of the run), the
process's wall time, and the seconds numba spent per compiled function, exclusive of the functions it
compiled inside (``top``: the largest; from numba's ``numba:compile`` events), with the number of
compiled signatures; each also in CPU seconds (``process_cpu_s``, ``numba_cpu_s``, ``top_cpu``), which a
machine loaded by other work inflates far less than the wall time. A benchmark, never a timed test.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

__all__ = ["CASES", "REALISM_CASES", "child_source", "run_case", "run_cold"]

_SHORT = {"duration": 0.01}
#: The realism combinations, flown by the paper's controller (what changes is the stages only).
REALISM_CASES: tuple[tuple[str, dict[str, Any]], ...] = (
    ("sensors", {"sensors.enabled": True}),
    ("network", {"network.enabled": True}),
    ("radio", {"network.command_link": "radio"}),
    ("rotors", {"airframe.model": "rotors", "physics.collisions": "off"}),
    ("aerodynamics", {"airframe.model": "rotors", "physics.collisions": "off", "aerodynamics.downwash": True}),
    ("collisions", {"physics.collisions": "on"}),
)
CASES: tuple[tuple[str, dict[str, Any]], ...] = (("paper", {}), *REALISM_CASES)

#: What a case's process runs: one ``quavmj.run`` with numba's compile events timed per function.
_CHILD = r'''
import json, sys, time
t0, c0 = time.perf_counter(), time.process_time()
overrides = json.loads(sys.argv[1])
import quavmj
from numba.core import event

class Timer(event.Listener):
    # seconds per compiled function, exclusive of the functions compiled inside it: wall and CPU
    # (the CPU seconds are what a loaded machine does not inflate)
    def __init__(self):
        self.stack, self.seconds, self.cpu, self.signatures = [], {}, {}, 0
    def on_start(self, ev):
        self.stack.append([time.perf_counter(), time.process_time(), 0.0, 0.0])
    def on_end(self, ev):
        start, cstart, inner, cinner = self.stack.pop()
        took, ctook = time.perf_counter() - start, time.process_time() - cstart
        if self.stack:
            self.stack[-1][2] += took
            self.stack[-1][3] += ctook
        d = ev.data.get("dispatcher")
        py = getattr(d, "py_func", None)
        name = f"{getattr(py, '__module__', '?')}.{getattr(py, '__qualname__', d)}"
        if name.split(".", 1)[0].startswith("quavmj_pipeline_"):
            name = "<generated step loop>"
        self.seconds[name] = self.seconds.get(name, 0.0) + took - inner
        self.cpu[name] = self.cpu.get(name, 0.0) + ctook - cinner
        self.signatures += 1

timer = Timer()
with event.install_listener("numba:compile", timer):
    res = quavmj.run("paper", overrides=overrides)
top = sorted(timer.seconds.items(), key=lambda kv: -kv[1])
top_cpu = sorted(timer.cpu.items(), key=lambda kv: -kv[1])
print(json.dumps({"status": res.status, "compile_s": res.summary.get("compile_s"),
                  "process_s": time.perf_counter() - t0, "process_cpu_s": time.process_time() - c0,
                  "signatures": timer.signatures, "numba_s": sum(timer.seconds.values()),
                  "numba_cpu_s": sum(timer.cpu.values()), "top": top[:12], "top_cpu": top_cpu[:12]}))
'''


def child_source() -> str:
    """The script each case's fresh process runs (``python -c``): one ``quavmj.run`` with numba's compile
    events timed per function."""
    return _CHILD


def _env(cache_home: Path, extra: dict[str, str] | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(cache_home)  # quavmj.cache roots its kernel cache there
    return {**env, **(extra or {})}


def _empty(cache_home: Path) -> Path:
    cwd = cache_home / "cwd"
    cwd.mkdir(parents=True, exist_ok=True)
    return cwd


def run_case(overrides: dict[str, Any], cache_home: Path, python: str = sys.executable,
             env: dict[str, str] | None = None) -> dict[str, Any]:
    """One case in a fresh process on the cache under ``cache_home`` (``env``: more variables); its figures."""
    # cwd: an empty folder, so that nothing named ``quavmj`` there (a source tree, the cache root itself;
    # ``-c`` puts the working directory first on sys.path) shadows the package ``python`` would import
    cwd = _empty(cache_home)
    proc = subprocess.run([python, "-c", _CHILD, json.dumps({**_SHORT, **overrides})], env=_env(cache_home, env),
                          cwd=cwd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RuntimeError(f"bench --cold: the case {overrides} failed: {tail}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def _study(cache_home: Path, out: Path, python: str) -> float:
    start = time.perf_counter()
    cli = "import sys; from quavmj.cli import main; sys.exit(main(sys.argv[1:]))"
    subprocess.run([python, "-c", cli, "study", "robustness", "--quick", "--out", str(out), "--quiet"],
                   env=_env(cache_home), cwd=_empty(cache_home), check=True)
    return time.perf_counter() - start


def run_cold(cases: tuple[tuple[str, dict[str, Any]], ...] = CASES, study: bool = False, repeat_warm: bool = False,
             log: Callable[[str], None] = print, python: str = sys.executable,
             env: dict[str, str] | None = None) -> dict[str, Any]:
    """Every case of ``cases`` (``paper`` on a cache of its own, the realism cases on one shared
    cache, in order), then the quick study if asked; the JSON-able report."""
    report: dict[str, Any] = {"cases": []}
    log(f"{'case':>14} | {'compile_s':>9} {'process_s':>9} {'cpu_s':>6} {'sigs':>5} | load (1, 5, 15 min) | largest compile")
    with tempfile.TemporaryDirectory(prefix="quavmj-cold-") as tmp:
        shared = Path(tmp) / "realism"
        for name, overrides in cases:
            home = Path(tmp) / name if name == "paper" else shared
            load = _load()
            row = {"case": name, "overrides": overrides, "load_before": load, **run_case(overrides, home, python, env)}
            report["cases"].append(row)
            big = row["top"][0] if row["top"] else ("-", 0.0)
            log(f"{name:>14} | {row['compile_s']:>9.1f} {row['process_s']:>9.1f} {row['process_cpu_s']:>6.1f} "
                f"{row['signatures']:>5} | {load:>19} |"
                f" {big[0]} {big[1]:.1f} s")
        if study:
            home = Path(tmp) / "study"
            load = _load()
            cold = _study(home, Path(tmp) / "study-out", python)
            row = {"case": "study", "load_before": load, "cold_s": cold}
            if repeat_warm:
                row["warm_s"] = _study(home, Path(tmp) / "study-out-warm", python)
            report["study"] = row
            log(f"{'study':>14} | cold {cold:.0f} s" + (f", warm {row['warm_s']:.0f} s" if repeat_warm else "") +
                f" | {load}")
    return report
