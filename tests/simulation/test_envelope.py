"""The plausibility envelope stops a run at the first step a state is beyond its limit, and only
then: just inside a limit the run goes on (``safety.*``, quavmj/simulation/envelope.py)."""

from __future__ import annotations

import pytest
from conftest import HoverPD

import quavmj

pytestmark = pytest.mark.compile_group("paper-loop-then-python-hosted", 3)


def _run(overrides: dict):
    sc = quavmj.load_scenario("hover", {"duration": 0.01, **overrides})
    return quavmj.run(sc, controller=HoverPD(sc.n, offsets=sc.agents.offsets))


@pytest.mark.parametrize("limit, status", [(0.99, "diverged"), (1.01, "ok")])
def test_a_speed_beyond_max_speed_stops_the_run_at_that_step(limit, status):
    """Agent 2 starts at 1 m/s along y (the others at rest) and only slows down after."""
    vel = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]
    res = _run({"agents.init_vel": vel, "safety.max_speed": limit})
    assert res.status == status, res.message
    if status == "diverged":
        assert res.message == "diverged at t = 0.000 s: agent 2 velocity left the plausibility envelope"
