"""The declared step pipeline: one list, both loops generated from it, a stage added in one line."""

from __future__ import annotations

from pathlib import Path

import dummy_stage
import numpy as np
import pytest
from conftest import HoverPD

import quavmj
from quavmj.simulation import pipeline
from quavmj.simulation.pipeline import PIPELINE, Stage


def test_the_pipeline_is_the_documented_order():
    assert [s.name for s in PIPELINE] == [
        "read_state", "check_envelope", "sensors", "neighbours", "control", "check_commands", "transmissions",
        "command_link", "disturbances", "aerodynamics", "separation", "actuation", "actuation", "actuation", "log", "measure",
        "mj_step"]
    text = pipeline.describe()
    assert text.splitlines()[4].startswith("5. control: ")
    assert text.splitlines()[2].startswith("3. sensors (when enabled): ")
    assert text.splitlines()[9].startswith("10. aerodynamics (when enabled): ")


def test_a_scenario_enables_its_stages_and_only_those():
    """The paper run has no realism stage in its loop; a rotor airframe swaps the actuation variant and
    brings the separation stage (collisions on by default); aerodynamics only when asked."""
    paper = pipeline.select(quavmj.load_scenario("paper"))
    assert [s.name for s in paper] == ["read_state", "check_envelope", "control", "check_commands", "transmissions",
                                       "disturbances", "actuation", "log", "measure", "mj_step"]
    assert [s.kernel for s in paper if s.name == "actuation"] == ["quavmj.simulation.stages.core:actuation"]
    assert pipeline.select(None) == paper
    rotors = pipeline.select(quavmj.load_scenario("paper", {"airframe.model": "rotors"}))
    assert [s.name for s in rotors if s not in paper] == ["separation", "actuation"]
    assert [s.kernel for s in rotors if s.name == "actuation"] == ["quavmj.simulation.stages.rotor:actuation"]
    lagged = pipeline.select(quavmj.load_scenario("paper", {"airframe.command_lag": 0.02}))
    assert [s.kernel for s in lagged if s.name == "actuation"] == ["quavmj.simulation.stages.lag:actuation"]
    assert [s.name for s in lagged if s not in paper] == ["actuation"]
    aero = pipeline.select(quavmj.load_scenario("paper", {"airframe.model": "rotors", "physics.collisions": "off",
                                                          "aerodynamics.ground_effect": True}))
    assert [s.name for s in aero if s not in paper] == ["aerodynamics", "actuation"]


def test_two_enabled_variants_of_one_stage_are_refused():
    both = (*PIPELINE, Stage("actuation", "quavmj.simulation.stages.core:actuation"))
    with pytest.raises(ValueError, match=r"more than one variant of stage \['actuation'\]"):
        pipeline.select(quavmj.load_scenario("paper"), both)


def test_generated_loop_calls_the_stages_in_declared_order():
    from quavmj.controllers.formation import formation_step

    plan = pipeline.compile_plan(formation_step, 2)
    source = Path(plan.run_chunk.py_func.__code__.co_filename).read_text()
    body = source[source.index("def run_chunk"):]
    calls = [body.index(f"stage{i}(") for i, s in enumerate(pipeline.select(None)) if ":" in s.kernel]
    assert calls == sorted(calls)
    assert body.index("stage1(") < body.index("control(") < body.index("stage3(") < body.index("stage4(")
    assert body.index("stage7(") < body.index("mj_step(")
    assert "if k % w.control_every == 0:" in body  # the controller's period: held between calls


def test_python_hosted_stages_split_the_pipeline_into_compiled_segments():
    plan = pipeline.compile_plan(None, 0, frozenset({"disturbances"}))
    kinds = [(kind, x if kind == "python" else "seg") for kind, x in plan.parts]
    assert kinds == [("compiled", "seg"), ("python", "control"), ("compiled", "seg"), ("python", "disturbances"),
                     ("compiled", "seg")]  # read+envelope | control | commands+transmissions | dist | rest
    with pytest.raises(ValueError, match="no stage named"):
        pipeline.compile_plan(None, 0, frozenset({"sensing"}))


@pytest.mark.parametrize("loop", ["compiled", "python"])
@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_a_new_stage_is_one_line_and_runs_where_declared(monkeypatch, loop):
    """A stage with its own state, inserted after `control`: it sees this step's command (the one
    the log stage records) in the compiled and in the Python loop, and changes nothing else."""
    sc = quavmj.load_scenario("paper", {"duration": 0.2, "output.log_every": 1})  # the tap records every step
    ctrl = HoverPD(4, offsets=sc.agents.offsets) if loop == "python" else None
    ref = quavmj.run(sc, controller=ctrl)
    i = [s.name for s in PIPELINE].index("control") + 1
    tapped = (*PIPELINE[:i], Stage("tap", "dummy_stage:tap", state="dummy_stage:make"), *PIPELINE[i:])
    monkeypatch.setattr(pipeline, "PIPELINE", tapped)
    dummy_stage.CREATED.clear()
    res = quavmj.run(sc, controller=HoverPD(4, offsets=sc.agents.offsets) if loop == "python" else None)
    assert res.summary["loop"] == loop
    (state,) = dummy_stage.CREATED
    np.testing.assert_array_equal(state.seen, res.series["thrust"])
    for key in ("pos", "quat", "thrust", "torque"):
        np.testing.assert_array_equal(res.series[key], ref.series[key], err_msg=key)


def test_read_only_inputs_run_the_loop_compiled_for_writable_ones():
    """numba types a read-only array apart from a writable one, so a scenario whose arrays arrive
    read-only (a drag model's coefficients, a frozen scenario's offsets) compiled the whole loop a
    second time (~20 s). The runner hands the loop arrays of its own: the same loop, the same types."""
    import numba

    from quavmj.config.scenario import load_scenario
    from quavmj.simulation.prepared import loop_args, prepare

    calm = prepare(load_scenario("hover", overrides={"duration": 0.01}), None, None)
    windy = prepare(load_scenario("hover", overrides={
        "duration": 0.01, "disturbance": [{"kind": "constant_wind", "velocity": [5.0, 0.0, 0.0]}],
        "airframe.drag_lin": [0.25, 0.25, 0.25], "airframe.drag_quad": [0.03, 0.03, 0.03]}), None, None)
    assert windy.plan.run_chunk is calm.plan.run_chunk
    assert numba.typeof(loop_args(windy, 0, 0)) == numba.typeof(loop_args(calm, 0, 0))
