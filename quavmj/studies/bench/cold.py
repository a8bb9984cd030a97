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
compiled signatures. A benchmark, never a timed test.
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
t0 = time.perf_counter()
overrides = json.loads(sys.argv[1])
import quavmj
from numba.core import event

class Timer(event.Listener):
    def __init__(self):
        self.stack, self.seconds, self.signatures = [], {}, 0
    def on_start(self, ev):
        self.stack.append([time.perf_counter(), 0.0])
    def on_end(self, ev):
        start, inner = self.stack.pop()
        took = time.perf_counter() - start
        if self.stack:
            self.stack[-1][1] += took
        d = ev.data.get("dispatcher")
        py = getattr(d, "py_func", None)
        name = f"{getattr(py, '__module__', '?')}.{getattr(py, '__qualname__', d)}"
        if name.split(".", 1)[0].startswith("quavmj_pipeline_"):
            name = "<generated step loop>"
        self.seconds[name] = self.seconds.get(name, 0.0) + took - inner
        self.signatures += 1

timer = Timer()
with event.install_listener("numba:compile", timer):
    res = quavmj.run("paper", overrides=overrides)
top = sorted(timer.seconds.items(), key=lambda kv: -kv[1])
print(json.dumps({"status": res.status, "compile_s": res.summary.get("compile_s"),
                  "process_s": time.perf_counter() - t0, "signatures": timer.signatures,
                  "numba_s": sum(timer.seconds.values()), "top": top[:12]}))
'''


def child_source() -> str:
    return _CHILD


def _env(cache_home: Path, extra: dict[str, str] | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(cache_home)  # quavmj.cache roots its kernel cache there
    return {**env, **(extra or {})}


def run_case(overrides: dict[str, Any], cache_home: Path, python: str = sys.executable,
             env: dict[str, str] | None = None) -> dict[str, Any]:
    """One case in a fresh process on the cache under ``cache_home`` (``env``: more variables); its figures."""
    cache_home.mkdir(parents=True, exist_ok=True)
    # cwd: the cache's folder, so that the working directory's own ``quavmj`` (``-c`` puts it first on
    # sys.path) does not shadow the one ``python`` (and PYTHONPATH) would import
    proc = subprocess.run([python, "-c", _CHILD, json.dumps({**_SHORT, **overrides})], env=_env(cache_home, env),
                          cwd=cache_home, capture_output=True, text=True, check=False)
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
    cache_home.mkdir(parents=True, exist_ok=True)
    subprocess.run([python, "-m", "quavmj", "study", "robustness", "--quick", "--out", str(out), "--quiet"],
                   env=_env(cache_home), cwd=cache_home, check=True)
    return time.perf_counter() - start


def run_cold(cases: tuple[tuple[str, dict[str, Any]], ...] = CASES, study: bool = False, repeat_warm: bool = False,
             log: Callable[[str], None] = print, python: str = sys.executable,
             env: dict[str, str] | None = None) -> dict[str, Any]:
    """Every case of ``cases`` (``paper`` on a cache of its own, the realism cases on one shared
    cache, in order), then the quick study if asked; the JSON-able report."""
    report: dict[str, Any] = {"cases": []}
    log(f"{'case':>14} | {'compile_s':>9} {'process_s':>9} {'sigs':>5} | load (1, 5, 15 min) | largest compile")
    with tempfile.TemporaryDirectory(prefix="quavmj-cold-") as tmp:
        shared = Path(tmp) / "realism"
        for name, overrides in cases:
            home = Path(tmp) / name if name == "paper" else shared
            load = _load()
            row = {"case": name, "overrides": overrides, "load_before": load, **run_case(overrides, home, python, env)}
            report["cases"].append(row)
            big = row["top"][0] if row["top"] else ("-", 0.0)
            log(f"{name:>14} | {row['compile_s']:>9.1f} {row['process_s']:>9.1f} {row['signatures']:>5} | {load:>19} |"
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
