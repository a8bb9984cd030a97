"""A sweep's plan and aggregates against independent expectations (issue 39), without running it.

Sample j of a sweep draws from ``default_rng([sample_seed, j])`` (quavmj.studies.sweep.plan): the
planned values are those draws, different samples differ, and the first k of a larger count are the
same runs. The aggregate's std is numpy's with ddof = 1 (the sample std), its percentiles numpy's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quavmj.config.scenario import load_scenario
from quavmj.studies.sweep.results import aggregate
from quavmj.studies.sweep.spec import parse_sweep, plan_runs

PATH = "controller.filters.eta_p"


def _sweep(count: int, sample_seed: int = 0, **random) -> dict:
    entry = {"path": PATH, "low": 0.02, "high": 0.08, **random}
    return {"name": "draws", "base": "paper", "duration": 0.1, "count": count, "sample_seed": sample_seed,
            "random": [entry]}


def test_each_sample_is_its_own_draw_of_the_stated_stream():
    runs = plan_runs(parse_sweep(_sweep(4, sample_seed=9)))
    assert len(runs) == 4, f"4 samples planned as {len(runs)} runs"
    want = [np.random.default_rng([9, j]).uniform(0.02, 0.08) for j in range(4)]
    got = [r.params[PATH] for r in runs]
    assert got == pytest.approx(want, rel=1e-15), f"sampled {got}, default_rng([9, j]).uniform: {want}"
    assert [r.sample for r in runs] == [0, 1, 2, 3]
    assert [r.scenario["controller"]["filters"]["eta_p"] for r in runs] == pytest.approx(want, rel=1e-15)


def test_scale_mode_multiplies_the_base_value_by_the_draw():
    base = load_scenario("paper").controller.filters.eta_p
    runs = plan_runs(parse_sweep(_sweep(3, sample_seed=2, low=0.5, high=1.5, mode="scale")))
    want = [base * np.random.default_rng([2, j]).uniform(0.5, 1.5) for j in range(3)]
    assert [r.params[PATH] for r in runs] == pytest.approx(want, rel=1e-12)


@settings(max_examples=10, deadline=None)
@given(count=st.integers(2, 6), sample_seed=st.integers(0, 2**31), limit=st.integers(1, 6))
def test_samples_differ_and_a_limit_plans_a_prefix(count, sample_seed, limit):
    spec = parse_sweep(_sweep(count, sample_seed))
    runs = plan_runs(spec)
    values = [r.params[PATH] for r in runs]
    assert len(set(values)) == count, f"{count} samples of seed {sample_seed} drew {values}"
    assert len({r.key for r in runs}) == count
    prefix = plan_runs(spec, limit=limit)
    assert [r.key for r in prefix] == [r.key for r in runs][:limit]


def _rows(values_by_axis: dict[str, list[float]]) -> list[dict]:
    rows = []
    for axis_value, values in values_by_axis.items():
        rows += [{"status": "ok", "x": axis_value, "m": v} for v in values]
    return rows


def test_aggregate_std_is_the_sample_std_and_the_percentiles_numpys():
    rows = _rows({"a": [1.0, 2.0, 4.0, 8.0], "b": [3.0, 5.0]})
    rows.append({"status": "failed", "x": "b", "m": None})  # counted, not averaged
    table = aggregate(rows, ["m"], {"x": ["x"]})
    by = {(r["group"], r["value"]): r for r in table}
    every = np.array([1.0, 2.0, 4.0, 8.0, 3.0, 5.0])
    for key, x, runs in ((("all", ""), every, 7), (("x", "a"), every[:4], 4), (("x", "b"), every[4:], 3)):
        r = by[key]
        assert (r["n"], r["runs"]) == (x.size, runs), key
        assert r["mean"] == pytest.approx(x.mean(), rel=1e-15)
        assert r["std"] == pytest.approx(x.std(ddof=1), rel=1e-15), (
            f"{key}: std {r['std']}, the sample std (ddof 1) {x.std(ddof=1)}, population {x.std()}")
        p5, p50, p95 = np.percentile(x, [5, 50, 95])
        assert (r["p5"], r["p50"], r["p95"]) == pytest.approx((p5, p50, p95), rel=1e-15)


def test_aggregate_of_one_value_has_std_zero_and_of_none_nan():
    table = aggregate([{"status": "ok", "m": 2.5}, {"status": "diverged", "m": 9.0}], ["m"], {})
    (r,) = table
    assert (r["n"], r["runs"], r["mean"], r["std"]) == (1, 2, 2.5, 0.0)
    (r,) = aggregate([{"status": "ok", "m": 2.5}, {"status": "ok", "m": math.nan}], ["m"], {})
    assert r["n"] == 1


@settings(max_examples=15, deadline=None)
@given(values=st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=12))
def test_aggregate_agrees_with_numpy_on_any_values(values):
    (r,) = aggregate([{"status": "ok", "m": v} for v in values], ["m"], {})
    x = np.asarray(values)
    assert r["mean"] == pytest.approx(x.mean(), rel=1e-12, abs=1e-9)
    assert r["std"] == pytest.approx(x.std(ddof=1), rel=1e-9, abs=1e-9)


def test_the_plan_nests_samples_then_grid_then_seeds():
    spec = parse_sweep({"name": "nest", "base": "paper", "duration": 0.1, "count": 2, "sample_seed": 4,
                        "seeds": [7, 8], "grid": [{"path": "controller.trigger", "values": ["aetm", "fixed"]}],
                        "random": [{"path": PATH, "low": 0.02, "high": 0.08}]})
    runs = plan_runs(spec)
    got = [(r.sample, r.params["controller.trigger"], r.seed) for r in runs]
    want = [(j, trig, seed) for j in range(2) for trig in ("aetm", "fixed") for seed in (7, 8)]
    assert got == want, f"plan order {got}"
    for r in runs:
        ctrl = r.scenario["controller"]
        assert r.scenario["seed"] == r.seed and ctrl["trigger_p"]["mode"] == ctrl["trigger_att"]["mode"] == r.params["controller.trigger"]
        assert r.params[PATH] == np.random.default_rng([4, r.sample]).uniform(0.02, 0.08)


def test_an_array_draw_is_planned_element_by_element():
    spec = parse_sweep({"name": "arr", "base": "paper", "duration": 0.1, "count": 1, "sample_seed": 3,
                        "random": [{"path": "agents.offsets", "dist": "normal", "mean": 0.0, "std": 0.1,
                                    "shape": [4, 3], "mode": "add"}]})
    (run,) = plan_runs(spec)
    base = np.asarray(load_scenario("paper").agents.offsets)
    want = base + np.random.default_rng([3, 0]).normal(0.0, 0.1, (4, 3))
    assert np.allclose(run.scenario["agents"]["offsets"], want, rtol=0, atol=1e-15)
    for i in range(4):
        for c in range(3):
            assert run.params[f"agents.offsets[{i},{c}]"] == want[i, c], (i, c)
