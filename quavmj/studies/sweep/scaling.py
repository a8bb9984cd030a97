"""Sweep scaling benchmark: 1 vs K local workers on one sweep, and Ray's overhead.

``python -m quavmj.studies.sweep.scaling [--runs 20] [--duration 10] [--workers 2] [--ray]``.
Not a test: the numbers depend on the machine and its load. Each configuration runs the
same sweep into a fresh directory, timed end to end (pool start-up included: that is
what a user waits for). Run it once beforehand so numba's cache is warm.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

__all__ = ["bench_sweep"]


def _spec(runs: int, duration: float) -> dict:
    # Distinct scenarios (seed is part of the key); the paper run otherwise.
    return {"name": "bench", "base": "paper", "duration": duration, "seeds": list(range(runs)),
            "metrics": ["max_track_err.max", "rate_att.agent1"]}


def bench_sweep(runs: int = 20, duration: float = 10.0, workers: int = 2, ray: bool = False) -> dict:
    """Wall time of a ``runs``-run sweep on 1 and ``workers`` local processes (and on Ray)."""
    from quavmj.studies.sweep.runner import sweep

    spec = _spec(runs, duration)
    out: dict = {"runs": runs, "duration_s": duration}
    with tempfile.TemporaryDirectory(prefix="quavmj-bench-") as tmp:
        for k in (1, workers):
            stamps: list[float] = []
            cpu0 = os.times()
            start = time.perf_counter()
            res = sweep(spec, Path(tmp) / f"local{k}", workers=k, progress=lambda *_: stamps.append(time.perf_counter()))
            out[f"local_{k}_s"] = time.perf_counter() - start
            cpu1 = os.times()  # the pool's workers are reaped at shutdown: their CPU time is in children_*
            child_cpu = (cpu1.children_user + cpu1.children_system) - (cpu0.children_user + cpu0.children_system)
            out[f"local_{k}_cores_obtained"] = child_cpu / out[f"local_{k}_s"]  # < k: other load shares the cores
            out[f"local_{k}_first_row_s"] = stamps[0] - start  # pool start-up + one run
            # Steady state: rows per second between the k-th and the last row (start-up excluded).
            out[f"local_{k}_steady_s_per_run"] = (stamps[-1] - stamps[k - 1]) / (len(stamps) - k)
            out[f"local_{k}_run_s_mean"] = sum(r["wall_s"] for r in res.rows) / len(res.rows)
        out["speedup"] = out["local_1_s"] / out[f"local_{workers}_s"]
        out["speedup_steady"] = out["local_1_steady_s_per_run"] / out[f"local_{workers}_steady_s_per_run"]
        out["load_avg_1min"] = os.getloadavg()[0]
        if ray:
            import ray as ray_mod

            start = time.perf_counter()
            ray_mod.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            out["ray_init_s"] = time.perf_counter() - start
            start = time.perf_counter()
            sweep(spec, Path(tmp) / "ray", backend="ray")
            out[f"ray_{workers}_s"] = time.perf_counter() - start
            start = time.perf_counter()
            ray_mod.shutdown()
            out["ray_shutdown_s"] = time.perf_counter() - start
            out["ray_overhead_s"] = out["ray_init_s"] + out[f"ray_{workers}_s"] + out["ray_shutdown_s"] - out[f"local_{workers}_s"]
    return out


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--ray", action="store_true")
    a = p.parse_args()
    print(json.dumps(bench_sweep(a.runs, a.duration, a.workers, a.ray), indent=2))
