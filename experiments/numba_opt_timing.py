"""Cold compile and speed of the controller kernel: -O1 scoped to quavmj's compiles (quavmj.numba_opt,
today) against -O1 for the whole process (``NUMBA_OPT=1``, what ``import quavmj`` used to set).

    .venv/bin/python experiments/numba_opt_timing.py [--repeat 2] [--n 4 64]

Each sample is a fresh process with an empty ``NUMBA_CACHE_DIR`` (a cold compile); ``cold`` is the
wall time of its first ``bench_controller(n)`` (the run's preparation, the compile and the timed
repeats), ``us/step`` the benchmark's median. The two settings are
interleaved so that both see the same load. The kernel is the benchmark's row (c), the controller's
compiled loop (quavmj.bench.rows). The only difference between the two settings is the level
of numba's LLVM target machine (the machine-code generator, created once per process): the
optimisation passes of quavmj's compiles are at -O1 in both.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

_SAMPLE = """
import json, sys, time
import numpy as np
from quavmj.studies import benchmark
t0 = time.perf_counter()
rows = {}
for n in %(ns)r:
    c0 = time.perf_counter()
    row = benchmark.bench_controller(n, steps=2000, repeats=5)["compiled"]
    rows[n] = {"cold_s": time.perf_counter() - c0, "us_per_step": row["us_per_step"]}
print(json.dumps(rows))
"""


def sample(ns: list[int], numba_opt: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_OPT", "NUMBA_CACHE_DIR")}
    if numba_opt is not None:
        env["NUMBA_OPT"] = numba_opt
    with tempfile.TemporaryDirectory() as cache:
        env["NUMBA_CACHE_DIR"] = cache
        out = subprocess.run([sys.executable, "-c", _SAMPLE % {"ns": ns}], env=env, capture_output=True, text=True,
                             check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--n", type=int, nargs="+", default=[4, 64])
    ap.add_argument("--first", type=int, default=0, help="1: the first pair starts with NUMBA_OPT=1")
    args = ap.parse_args()
    settings = (("scoped (today)", None), ("NUMBA_OPT=1 (before)", "1"))
    for i in range(args.repeat):
        for label, opt in settings[::-1] if (i + args.first) % 2 else settings:  # alternate which goes first
            rows = sample(args.n, opt)
            print(f"{i}  {label:22s}", "  ".join(f"N={n}: cold {r['cold_s']:.1f} s, {r['us_per_step']:.2f} us/step"
                                                 for n, r in rows.items()), flush=True)


if __name__ == "__main__":
    main()
