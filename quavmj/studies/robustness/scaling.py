"""Robustness-study scaling benchmark: the same small study on 1 and K local workers.

``python -m quavmj.studies.robustness.scaling [--workers 2] [--seeds 4] [--duration 10]``.
Not a test: the numbers depend on the machine and its load (``load_avg_1min`` is reported). The
study is the shipped one cut down to the paper's three triggers and SE(3) on the command-latency
axis, with its bisection rounds, so the measurement includes what the full study has between rows:
round barriers (a round waits for its slowest run) and pool start-up per round. Run it once
beforehand so that the compiled kernels are cached.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import tempfile
import time
from pathlib import Path

from quavmj.studies.robustness import default_study_file, study
from quavmj.studies.robustness.spec import load_study

__all__ = ["bench_study"]


def _small(seeds: int, duration: float):
    spec = load_study(default_study_file())
    keep = [c for c in spec.controllers if c.name in ("AETM", "fixed", "time", "SE(3)")]
    axis = spec.axis("command latency")
    return dataclasses.replace(spec, name="scaling", duration=duration, settle_s=min(spec.settle_s, duration / 2),
                               seeds=seeds, controllers=tuple(keep), axes=(axis,), crosses=(), max_rounds=3)


def bench_study(workers: int = 2, seeds: int = 4, duration: float = 10.0) -> dict:
    """Wall time of one small study on 1 and ``workers`` processes, and the speed-up."""

    spec = _small(seeds, duration)
    out: dict = {"seeds": seeds, "duration_s": duration}
    with tempfile.TemporaryDirectory(prefix="quavmj-bench-") as tmp:
        for k in (1, workers):
            cpu0 = os.times()
            start = time.perf_counter()
            res = study(spec, Path(tmp) / f"w{k}", workers=k, report=False)
            out[f"workers_{k}_s"] = time.perf_counter() - start
            cpu1 = os.times()
            child = (cpu1.children_user + cpu1.children_system) - (cpu0.children_user + cpu0.children_system)
            out[f"workers_{k}_cores_obtained"] = child / out[f"workers_{k}_s"]
            out[f"workers_{k}_runs"] = res.runs
            out[f"workers_{k}_rounds"] = res.rounds
    out["speedup"] = out["workers_1_s"] / out[f"workers_{workers}_s"]
    out["load_avg_1min"] = os.getloadavg()[0]
    return out


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--duration", type=float, default=10.0)
    a = p.parse_args()
    print(json.dumps(bench_study(a.workers, a.seeds, a.duration), indent=2))
