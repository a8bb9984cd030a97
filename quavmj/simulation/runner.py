"""Closed-loop runs: a Scenario in, a Result (and optionally a run directory) out.

``run`` is the one Python entry point that the CLI, the tests, the paper reproduction and the
sweeps all use. It builds the MuJoCo scene, the disturbances and the controller from the
scenario, compiles the step pipeline (``quavmj.simulation.pipeline``) for this run, steps it in
chunks at the physics rate, and turns the log into the arrays and metrics of the run directory
(``quavmj.simulation.metrics``).

Whether the run takes the compiled loop or the Python loop is decided here, once: a stage runs
in Python when it must (a controller without a compiled ``kernel``; a user's per-step
disturbance callable); everything else stays compiled, in the declared order either way.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from quavmj.config.inert import InertKeyWarning
from quavmj.config.scenario import Scenario, load_scenario
from quavmj.config.tables.randomize import Randomize
from quavmj.controllers.interface import Controller
from quavmj.outputs.rundir.lock import RunLock, check_run_dir, open_run_dir
from quavmj.outputs.units import units_table
from quavmj.physics import disturbances as dist_mod
from quavmj.physics import wrench_callback
from quavmj.physics.mjlib import pointers
from quavmj.simulation import controller_binding as binding
from quavmj.simulation import envelope, metrics, pipeline, run_budget, warmup
from quavmj.simulation.prepared import CHUNK, PreparedRun, chunk_inputs, hosted_stages, loop_args, prepare, scene_phase
from quavmj.simulation.result import RecordingFailed, Result
from quavmj.simulation.stages import measure as measure_stage
from quavmj.simulation.writing import background_recorder, insert_after, stage_events, write_outputs

if TYPE_CHECKING:  # rerun is imported only by a run that records (start-up time)
    from quavmj.outputs.rerun.writer_thread import BackgroundRecorder

__all__ = ["run", "Result", "RecordingFailed"]


INTERRUPTED = -1  # _step_all's code for Ctrl-C between chunks

GROUP_STATE = metrics.GROUP_STATE


# --------------------------------------------------------------------------------------------


def _warm_up(r: PreparedRun, earlier_s: float = 0.0) -> float:
    """Compile the run's loop (or load it from the cache) before the clock starts; its seconds.

    The loop is compiled for the types of the first chunk's arguments, which every chunk shares,
    so nothing compiles once the steps are timed (``compile_s`` apart from ``wall_s``).
    """
    start = time.perf_counter()
    if r.scene.wrench_mode:  # the commands reach MuJoCo only through it (quavmj.physics.wrench_callback)
        wrench_callback.install()
    m_ptr, d_ptr = pointers(r.scene.model, r.scene.data)
    w = r.w
    r.w = w.with_chunk(chunk_inputs(r, 0, min(r.sc.steps, CHUNK)))
    args = loop_args(r, m_ptr, d_ptr)
    r.w = w
    if r.plan.compiled:
        calls = [(r.plan.run_chunk, (0, 0, *r.plan.chunk_args(args)))]
    else:
        calls = [(fn, (0, *args)) for kind, fn in r.plan.parts if kind == "compiled"]
    warmup.warm_up(calls, earlier_s)
    return time.perf_counter() - start


def _step_all(r: PreparedRun, progress: Callable[[int], None] | None, recorder: BackgroundRecorder | None = None) -> tuple[int, int]:
    """Run every step in chunks; returns ``(k_end, code)``. After each chunk the rows it logged are
    handed to ``recorder``, which writes them while the next chunk steps (the compiled loop
    releases the GIL)."""
    steps, every = r.sc.steps, r.sc.output.log_every
    if r.scene.wrench_mode:  # installed by _warm_up; idempotent
        wrench_callback.install()
    m_ptr, d_ptr = pointers(r.scene.model, r.scene.data)
    done = 0
    try:
        for k0 in range(0, steps, CHUNK):
            k1 = min(steps, k0 + CHUNK)
            r.w = r.w.with_chunk(chunk_inputs(r, k0, k1))
            args = loop_args(r, m_ptr, d_ptr)
            if recorder is not None:
                recorder.stepping()
            if r.plan.compiled:
                done, code = r.plan.run_chunk(k0, k1, *r.plan.chunk_args(args))
            else:
                done, code = pipeline.run_python(r.plan, k0, k1, args, hosted_stages(r, r.w))
            if recorder is not None:
                recorder.feed(-(-done // every))
            if progress is not None:
                progress(done - k0)
            if code != envelope.OK:
                return done, code
    except KeyboardInterrupt:  # between chunks: keep what is computed, say so
        return done, INTERRUPTED
    return steps, envelope.OK


# --------------------------------------------------------------------------------------------


def run(
    scenario: Scenario | str | Path | dict = "paper",
    *,
    overrides: dict[str, Any] | None = None,
    out_dir: str | Path | None = None,
    force: bool = False,
    progress: Callable[[int], None] | None = None,
    controller: Controller | None = None,
    disturbance: dist_mod.Disturbance | None = None,
    phase: Callable[[str], None] | None = None,
) -> Result:
    """Run one scenario headless and return its Result (and write DIR/ files if ``out_dir``).

    Args:
        scenario: a Scenario, a built-in name (``"paper"``), a TOML path or a table.
        overrides: ``{"key.path": value}`` applied before validation (the CLI's ``--set``).
        out_dir: write ``scenario.toml``, ``timeseries.npz``, ``summary.json`` (and
            ``recording.rrd`` when ``output.record``, written while the loop steps) there, each
            atomically, under the directory's run lock (``quavmj.outputs.rundir.lock``). An existing
            directory is refused unless ``force`` (which first removes the earlier run's outputs)
            or it holds only a killed run's leftovers; one another run holds is refused.
        progress: called with the number of steps done after each chunk.
        phase: called with what the run does after the loop (``"writing timeseries.npz …"``), for
            a progress display that would otherwise sit still while the files are written.
        controller: any object with the ``quavmj.controllers.interface.Controller`` protocol,
            instead of the scenario's formation controller.
        disturbance: a ``quavmj.physics.disturbances.Disturbance`` instead of the scenario's terms.

    Raises:
        ConfigError / ValueError: bad input, before anything runs or is written.
        RunDirLocked: another run holds ``out_dir``.
        OutputWriteError: an output could not be written (a full disk); nothing partial is left.
        RecordingFailed: the recording could not be written (removed); the other files were.
    """
    sc = load_scenario(scenario, overrides)
    if sc.randomize != Randomize():  # the environments draw it per episode; a run has no episodes
        warnings.warn(f"randomize: the [randomize] table ({', '.join(sc.randomize.ranges())}) is drawn by the "
                      "environments at each reset; quavmj run flies the scenario's own values", InertKeyWarning,
                      stacklevel=2)
    if out_dir is not None:
        check_run_dir(out_dir, force)
        if sc.output.mcap:  # the mcap extra is there, before anything runs
            from quavmj.outputs.mcap import check_available

            check_available()
    # The compile notice is up before anything compiles: a controller's reset may compile its
    # kernel while the run is prepared, long before the loop is warmed up.
    with warmup.announce() as early:
        try:
            r = prepare(sc, controller, disturbance, scene_phase(sc.n, phase))
        except MemoryError as err:  # a limit the estimate did not see: one line naming the key, not a traceback
            raise run_budget.out_of_memory(sc, err) from None
    # compile_s: every compile of the run, the ones while preparing and the loop's (or its cache load)
    compile_s = early.seconds + _warm_up(r, early.seconds)  # bad input is rejected above: a compile announced is a run that starts
    lock = open_run_dir(out_dir, force) if out_dir is not None else None
    try:
        return _run_locked(r, compile_s, lock, progress, phase)
    except RecordingFailed:  # the npz and summary are written: a finished run
        raise
    except MemoryError as err:
        if lock is not None:
            lock.abandon()
        raise run_budget.out_of_memory(sc, err, int(r.controller.signals.shape[1]),
                                       len(binding.loops(r.controller))) from None
    except BaseException:  # stopped before its summary (a signal while writing, a full disk): no
        if lock is not None:  # unmarked files; the lock file marks the directory as re-runnable
            lock.abandon()
        raise
    finally:
        if lock is not None:
            lock.release()


def _run_locked(r: PreparedRun, compile_s: float, lock: RunLock | None, progress: Callable[[int], None] | None,
                phase: Callable[[str], None] | None) -> Result:
    """Step, measure and write a prepared run (into ``lock.path``, which the caller holds)."""
    sc = r.sc
    out = lock.path if lock is not None else None
    recorder = background_recorder(r, out / "recording.rrd") if out is not None and sc.output.record else None

    start = time.perf_counter()
    try:
        k_end, code = _step_all(r, progress, recorder)
        wall = time.perf_counter() - start
        rows = -(-k_end // sc.output.log_every)
        series = metrics.series(r, 0, rows)
    except BaseException:
        if recorder is not None:  # no half-written recording left behind
            recorder.abort()
        raise
    h = sc.physics.timestep
    recording_error, recording_s = None, None
    if recorder is not None:  # the rows of the last window and rerun's footer are left to write
        if phase is not None:
            phase("finishing recording.rrd …")
        t0 = time.perf_counter()
        try:
            recorder.finish(rows, lambda r0, r1: {k: v[r0:r1] for k, v in series.items()})
        except Exception as err:  # the run's results are still written below
            recording_error = err
        recording_s = time.perf_counter() - t0
    status, message = "ok", ""
    if code == INTERRUPTED:
        status, message = "interrupted", f"interrupted at t = {k_end * h:.3f} s"
    elif code != envelope.OK:
        agent, what = (int(x) for x in r.w.stop)
        status, message = "diverged", (r.failure if code == envelope.CONTROLLER_ERROR else
                                       envelope.divergence_message(k_end, code, agent, what, h, r.controller_name))
    summary = metrics.summary(r, series, status, message, wall, k_end)
    summary = insert_after(summary, "real_time_factor", compile_s=compile_s)
    if recording_s is not None:
        summary["recording_finish_s"] = recording_s
    if recording_error is not None:  # the mark that lets the same command run again (run_lock.killed_run_only)
        summary["recording_failed"] = str(recording_error).splitlines()[0] if str(recording_error) else "failed"
    if status == "ok" and sc.safety.strict and not summary["constraints_held"]:
        first = min(
            ((a["first_violation_s"][g], a["agent"], g) for a in summary["agents"] for g in GROUP_STATE
             if a["first_violation_s"][g] is not None),
        )
        status = "violated"
        message = f"constraint violated at t = {first[0]:.3f} s: agent {first[1]} group {first[2]}"
        summary["status"], summary["message"] = status, message
    summary["units"] = units_table(summary)
    events = measure_stage.events(r, metrics.measured(r), k_end)
    events.update(stage_events(r, k_end))
    result = Result(sc, status, message, series, summary, out, events)
    if out is not None:
        if phase is not None:
            phase("writing timeseries.npz …")
        write_outputs(result, recording=recorder is None, control_every=r.w.control_every)
    if recording_error is not None:
        (out / "recording.rrd").unlink(missing_ok=True)  # never a partial file under the final name
        raise RecordingFailed(f"recording.rrd not written ({recording_error}); the run's other files are in {out}",
                              result) from recording_error
    return result


