"""Warm step-loop speed of two source trees, interleaved (issue 37: within 5 % of the bench rows).

``python warm_speed.py OLD_TREE NEW_TREE [ROUNDS]``: each round runs, in a fresh process per tree
(``PYTHONPATH=<tree>``, caches warm after the first round), the rows of ``quavmj bench`` the issue
names: the paper run at N = 4 and 64 (row (d)) and the realism row (f) at N = 4 and 64, and prints
the median µs per step of each tree and their ratio, with the load average. A benchmark script.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

_CHILD = r'''
import json, sys
from quavmj.bench.rows import REALISM, bench_closed_loop
rows = {}
for n, dur in ((4, 5.0), (64, 0.5)):
    rows[f"paper N={n}"] = bench_closed_loop(n, dur, repeats=5)["us_per_step"]
    rows[f"realism N={n}"] = bench_closed_loop(n, dur, repeats=5, **REALISM)["us_per_step"]
print(json.dumps(rows))
'''


def measure(tree: str) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": tree}
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", _CHILD], env=env, cwd="/", capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str]) -> int:
    old, new = argv[0], argv[1]
    rounds = int(argv[2]) if len(argv) > 2 else 3
    got: dict[str, list[dict]] = {"old": [], "new": []}
    for r in range(rounds + 1):  # round 0 warms both caches and is not counted
        for name, tree in (("old", old), ("new", new)) if r % 2 else (("new", new), ("old", old)):
            rows = measure(tree)
            if r:
                got[name].append(rows)
            print(f"round {r} {name} load {os.getloadavg()[0]:.1f}: " +
                  ", ".join(f"{k} {v:.1f}" for k, v in rows.items()), flush=True)
    for key in got["old"][0]:
        o = float(np.median([g[key] for g in got["old"]]))
        n = float(np.median([g[key] for g in got["new"]]))
        print(f"{key:>14}: old {o:7.1f} µs  new {n:7.1f} µs  new/old {n / o:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
