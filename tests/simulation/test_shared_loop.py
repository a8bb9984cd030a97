"""The shared realism loop (issue 37): one compiled signature for every combination of realism
stages, the paper's lean loop untouched, and the same bits as each combination's own loop."""

from __future__ import annotations

import functools
from pathlib import Path

import numba
import numpy as np
import pytest

from quavmj.config.scenario import load_scenario
from quavmj.simulation import pipeline
from quavmj.simulation.loops.null_states import NULLS, null_state, state_class_name
from quavmj.simulation.prepared import loop_args, prepare

#: Scenarios that between them enable every stage with a state (the three actuation variants exclude
#: each other); the hover scenario, 10 ms.
COMBOS = {
    "sensors": {"sensors.enabled": True},
    "network_radio_collisions": {"network.enabled": True, "network.command_link": "radio", "physics.collisions": "on"},
    "lag": {"airframe.command_lag": 0.02},
    "rotors_aero": {"airframe.model": "rotors", "aerodynamics.downwash": True, "aerodynamics.rotor_drag": True},
}


@functools.lru_cache(maxsize=None)
def _prepared(name: str):
    overrides = {"duration": 0.01, **({} if name == "paper" else COMBOS[name])}
    return prepare(load_scenario("hover", overrides=overrides), None, None)


def test_every_stage_state_has_a_null_state_of_the_same_numba_type():
    """The loop is compiled for the types of its arguments: a null state whose type differs from the
    real one (a dtype, a dimension, a new field) would compile the loop again for that run."""
    seen = set()
    for name in COMBOS:
        r = _prepared(name)
        for stage, state in r.plan.with_states(r.states):
            if state is None:
                continue
            assert numba.typeof(null_state(stage.state)) == numba.typeof(state), (name, stage.name)
            seen.add(stage.state)
    assert seen == {s.state for s in pipeline.PIPELINE if s.state}  # every stage with a state, checked
    assert {state_class_name(f) for f in seen} == set(NULLS)  # and every null form against a real state


def test_realism_combinations_share_one_loop_and_one_signature():
    """Every combination of realism stages runs the same compiled function with arguments of the
    same types: a further combination compiles nothing (only the paper's stages run the lean loop)."""
    plans = {name: _prepared(name) for name in COMBOS}
    loops = {r.plan.run_chunk for r in plans.values()}
    assert len(loops) == 1
    paper = _prepared("paper")
    assert paper.plan.realism is None and paper.plan.run_chunk not in loops
    types = {numba.typeof(r.plan.chunk_args(loop_args(r, 0, 0))) for r in plans.values()}
    assert len(types) == 1


def test_realism_arguments_pass_the_runs_own_states_and_flag_its_stages():
    """The flags are set exactly for the stages the run enables (and the stages every run has); each
    enabled stage gets the run's own state object, each other one a zero-sized null state."""
    r = _prepared("sensors")
    args = r.plan.chunk_args(loop_args(r, 0, 0))
    on = args[4]
    chosen = set(r.plan.pipeline)
    assert on.tolist() == [s in chosen for s in pipeline.PIPELINE]
    full = [s for s in pipeline.PIPELINE if s.state]
    states = args[5:5 + len(full)]
    own = dict(zip([s for s in r.plan.pipeline if s.state], r.states))
    for stage, state in zip(full, states):
        if stage in own:
            assert state is own[stage]
        else:
            assert all(getattr(a, "size", 0) == 0 for a in state if isinstance(a, np.ndarray))
    assert args[5 + len(full):] == r.kernel_args


def test_the_paper_run_keeps_its_own_loop_source():
    """The reference: the paper's stages generate exactly today's lean loop (no flags, no realism
    stage), so its cached build and its bits are those of the reference runs."""
    from quavmj.controllers.formation import formation_step

    plan = pipeline.compile_plan(formation_step, 2)
    assert plan.realism is None
    source = Path(plan.run_chunk.py_func.__code__.co_filename).read_text()
    assert " on," not in source and "if on[" not in source
    assert "sensing_stage" not in source


def test_a_pipeline_stage_without_a_null_state_gets_its_own_loop(monkeypatch):
    """A stage added to the pipeline without a null form is not forced into the shared loop."""
    monkeypatch.delitem(NULLS, "LagState")
    chosen = pipeline.select(load_scenario("hover", overrides={"sensors.enabled": True}))
    from quavmj.controllers.formation import formation_step

    plan = pipeline.compile_plan(formation_step, 2, pipeline=chosen)
    assert plan.realism is None


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sensors", "rotors_aero"])
def test_the_shared_loop_gives_the_bits_of_the_combinations_own_loop(name, monkeypatch):
    """The same run through the shared realism loop and through the loop of exactly its stages (as
    before issue 37): every logged array bit for bit."""
    import quavmj

    overrides = {"duration": 0.3, **COMBOS[name]}
    shared = quavmj.run("hover", overrides=overrides)
    monkeypatch.setattr(pipeline, "compile_plan", functools.partial(pipeline.compile_plan, shared_loop=False))
    own = quavmj.run("hover", overrides=overrides)
    assert set(shared.series) == set(own.series)
    for key in shared.series:
        a, b = np.asarray(shared.series[key]), np.asarray(own.series[key])
        assert a.dtype == b.dtype and a.shape == b.shape, key
        assert np.array_equal(np.ascontiguousarray(a).view(np.uint8), np.ascontiguousarray(b).view(np.uint8)), key
