"""What a run reports about its constraints, against margins computed here from the logged state
and the bounds' closed form (``b(t) = const + exp_amp·exp(−exp_rate·t)``), not the run's own code."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import HoverPD

import quavmj

pytestmark = pytest.mark.compile_group("paper-loop-then-python-hosted", 1)

H = 1e-3
#: The upper velocity bound on vx alone: 10 e^{−10t} − 5 crosses zero at t = ln 2 / 10 = 69.3 ms,
#: while a quad of the hover scenario starting at rest still moves slowly; vy, vz keep 4 m/s.
VX_UPPER = {"const": [-5.0, 4.0, 4.0], "exp_amp": [10.0, 0.0, 0.0], "exp_rate": [10.0, 0.0, 0.0]}


def _run(upper: dict, duration: float, out_dir=None):
    sc = quavmj.load_scenario("hover", {"duration": duration, "output.log_every": 1,
                                        "constraints.velocity.upper": upper,
                                        "constraints.velocity.lower": {"const": [-4.0, -4.0, -4.0]}})
    return quavmj.run(sc, controller=HoverPD(sc.n, offsets=sc.agents.offsets), out_dir=out_dir)


@pytest.fixture(scope="module")
def one_axis(tmp_path_factory):
    out = tmp_path_factory.mktemp("one_axis") / "run"
    res = _run(VX_UPPER, 0.12, out)
    t, vel = res.series["t"], res.series["vel"]
    hi = np.array(VX_UPPER["const"]) + np.array(VX_UPPER["exp_amp"]) * np.exp(-np.outer(t, VX_UPPER["exp_rate"]))
    margin = np.minimum(hi[:, None, :] - vel, vel + 4.0)  # (T, N, 3): the lower bound is −4 m/s
    return res, out, t, margin


def test_a_violation_on_one_axis_is_reported_with_its_time(one_axis):
    """Only vx crosses its bound (the other axes keep a margin of more than 3 m/s): the summary's
    p2 group says violated, at the first step whose vx margin is negative, for every agent."""
    res, _, t, margin = one_axis
    assert (margin[:, :, 1:] > 3.0).all() and (margin[:, :, 0] < 0).any(axis=0).all()
    assert not res.summary["constraints_held"]
    for i, agent in enumerate(res.summary["agents"]):
        first = t[np.argmax(margin[:, i, 0] < 0)]
        assert agent["first_violation_s"]["p2"] == pytest.approx(first, abs=1e-12), i
        assert agent["min_margin"]["p2"] == pytest.approx(margin[:, i, 0].min(), abs=1e-9), i
        assert agent["first_violation_s"]["p1"] is None


def test_the_run_directory_reads_back_the_same_one_axis_violation(one_axis):
    """RunData (figures, claims, compare) computes margins from the files: the same first exit."""
    from quavmj.outputs.rundir.data import RunData

    _, out, t, margin = one_axis
    run = RunData(out)
    try:
        k = int(np.argmax((margin[:, :, 0] < 0).any(axis=1)))
        assert run.first_exit("p2") == (pytest.approx(t[k], abs=1e-12), int(np.argmax(margin[k, :, 0] < 0)))
        np.testing.assert_allclose(run.margin("p2"), margin.min(axis=2), rtol=0, atol=1e-12)
    finally:
        run.close()


def test_a_bound_violated_from_the_first_step_is_reported_at_t_0():
    res = _run({"const": [-1.0, 4.0, 4.0]}, 0.01)
    for agent in res.summary["agents"]:
        assert agent["first_violation_s"]["p2"] == 0.0


def test_the_position_margin_is_taken_in_the_box_around_each_agents_reference():
    """p1 is the box ±(4, 4, 2) m around y₀ + χ_i (the hover leader y₀ = (0, 0, 1)). Agents
    starting 0.5 m below their slots are closest to the lower z face: margin 1.5 m at t = 0, the
    summary's min_margin.p1 the least of x − (y₀ + χ − hw) and (y₀ + χ + hw) − x over the run."""
    sc = quavmj.load_scenario("hover", {"duration": 0.05, "output.log_every": 1})
    init = np.asarray(sc.agents.offsets) + [0.0, 0.0, 0.5]  # z = 0.5, the slot at z = 1
    sc = quavmj.load_scenario("hover", {"duration": 0.05, "output.log_every": 1, "agents.init_pos": init.tolist()})
    res = quavmj.run(sc, controller=HoverPD(sc.n, offsets=sc.agents.offsets))
    ref = np.asarray(sc.agents.offsets) + [0.0, 0.0, 1.0]
    hw = np.array([4.0, 4.0, 2.0])
    x = res.series["pos"]
    margin = np.minimum(ref + hw - x, x - (ref - hw)).min(axis=(0, 2))  # (N,)
    np.testing.assert_allclose(margin, 1.5, atol=0.01)  # the z lower face, moving up a little
    for i, agent in enumerate(res.summary["agents"]):
        assert agent["min_margin"]["p1"] == pytest.approx(margin[i], abs=1e-12), i
