"""A stage of its own, for tests/simulation/test_pipeline.py: adding a stage is one ``Stage`` line in
``PIPELINE`` plus a module like this one (its function and, if it keeps arrays, their factory)."""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

CREATED: list = []  # the states made, so that a test can read them after the run


class ThrustTap(NamedTuple):
    seen: np.ndarray  # (steps, N) N, the thrust commanded at each step


def make(run) -> ThrustTap:
    state = ThrustTap(np.full((run.sc.steps, run.sc.n), np.nan))
    CREATED.append(state)
    return state


@numba.njit(cache=True)
def tap(k, w, st):
    st.seen[k] = w.thrust
    return 0
