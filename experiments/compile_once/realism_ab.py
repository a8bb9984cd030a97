"""Warm speed of the realism row (f) through the shared loop against the combination's own loop,
interleaved in one process (issue 37: within 5 % of today's row).

The combination's own loop (``compile_plan(..., shared_loop=False)``) is generated from the same
source as before issue 37, so the pairs compare the old and the new loop on the same machine at the
same moment; the ratio of each pair cancels the drift of a loaded VM. ``python realism_ab.py [PAIRS]``.
"""

from __future__ import annotations

import functools
import os
import sys

import numpy as np

import quavmj
from quavmj.bench.rows import REALISM, scenario_for
from quavmj.config.scenario import load_scenario
from quavmj.simulation import pipeline

_compile_plan = pipeline.compile_plan


def step_us(sc, shared: bool) -> float:
    pipeline.compile_plan = functools.partial(_compile_plan, shared_loop=shared)
    try:
        s = quavmj.run(sc).summary
    finally:
        pipeline.compile_plan = _compile_plan
    return s["wall_s"] / s["steps"] * 1e6


def main(argv: list[str]) -> int:
    pairs = int(argv[0]) if argv else 7
    for n, dur in ((4, 5.0), (64, 0.5)):
        sc = load_scenario(scenario_for(n, dur, **REALISM))
        warm = load_scenario(scenario_for(n, 0.01, **REALISM))
        step_us(warm, True), step_us(warm, False)  # compile or load both loops
        ratios, own, shared = [], [], []
        for i in range(pairs):
            order = (True, False) if i % 2 else (False, True)
            got = {s: step_us(sc, s) for s in order}
            own.append(got[False])
            shared.append(got[True])
            ratios.append(got[True] / got[False])
        print(f"realism N={n}: own loop {np.median(own):.1f} µs, shared loop {np.median(shared):.1f} µs, "
              f"median pair ratio shared/own {np.median(ratios):.3f} (pairs {', '.join(f'{r:.2f}' for r in ratios)}), "
              f"load {os.getloadavg()[0]:.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
