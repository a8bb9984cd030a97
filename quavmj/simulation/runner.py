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

import importlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import mujoco
import numpy as np

from quavmj.config.controller_kinds import check_protocol
from quavmj.config.scenario import Scenario, dump_scenario, load_scenario
from quavmj.config.schema import ConfigError
from quavmj.controllers.interface import Controller
from quavmj.errors import QuavmjError
from quavmj.outputs.rundir.files import write_atomic, write_npz_atomic
from quavmj.outputs.rundir.lock import RunLock, check_run_dir, open_run_dir
from quavmj.outputs.units import units_table
from quavmj.physics import disturbances as dist_mod
from quavmj.physics import leader as leader_mod
from quavmj.physics import wrench_callback
from quavmj.physics.mjlib import mj_step_c, pointers
from quavmj.physics.scene import Scene, build_scene
from quavmj.simulation import controller_binding as binding
from quavmj.simulation import envelope, metrics, pipeline, run_budget, warmup
from quavmj.simulation.buffers import ChunkInputs, Envelope, MjArrays, PlantIndex, StepData, make_buffers, make_log
from quavmj.simulation.compose import build_controller, build_disturbance
from quavmj.simulation.loop_types import writable
from quavmj.simulation.scenario_scene import scene_config
from quavmj.simulation.stages import core as stages
from quavmj.simulation.stages import measure as measure_stage

if TYPE_CHECKING:  # rerun is imported only by a run that records (start-up time)
    from quavmj.outputs.rerun.writer_thread import BackgroundRecorder

__all__ = ["Result", "RecordingFailed", "run", "write_outputs", "CHUNK", "PreparedRun", "prepare", "chunk_inputs", "loop_args"]

#: Steps per call of the loop: progress, Ctrl-C and disturbance refills happen between chunks.
CHUNK = 1000

INTERRUPTED = -1  # _step_all's code for Ctrl-C between chunks

GROUP_STATE = metrics.GROUP_STATE


class RecordingFailed(QuavmjError, RuntimeError):
    """The recording could not be written (and was removed); the run's other files were written.

    ``result`` is the run's Result, as ``run`` would have returned it.
    """

    def __init__(self, message: str, result: "Result") -> None:
        super().__init__(message)
        self.result = result


@dataclass
class Result:
    """What a run produced.

    Attributes:
        scenario: the resolved scenario.
        status: ``"ok"``, ``"diverged"`` (the state left the plausibility envelope or became
            non-finite: the series stop there) or ``"violated"`` (a constraint was crossed and
            ``safety.strict`` asked for that to be fatal).
        message: one line saying what happened (empty when ok).
        series: the arrays of ``timeseries.npz`` with one row per logged step (``output.log_every``).
        summary: the content of ``summary.json``.
        out_dir: where the files were written, if anywhere.
        events: the arrays of ``timeseries.npz`` with one row per physics step, whatever is
            logged (``transmit_<loop>``: every transmission of every loop).
    """

    scenario: Scenario
    status: str
    message: str
    series: dict[str, np.ndarray]
    summary: dict[str, Any]
    out_dir: Path | None = None
    events: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


# --------------------------------------------------------------------------------------------


@dataclass
class PreparedRun:
    """Everything one run allocates, built and validated before the first step."""

    sc: Scenario
    scene: Scene
    controller: Controller
    disturbance: dist_mod.Disturbance
    w: StepData  # what every stage sees (its ``chunk`` is replaced per chunk)
    plan: pipeline.Plan
    states: tuple  # the stage states of the plan, in declared order
    kernel_args: tuple  # the controller kernel's arguments (empty when it runs in Python)
    t: np.ndarray  # (steps,) step start times
    per_step_disturbance: bool
    controller_name: str = ""  # for messages: the scenario's kind, or the class of a passed object
    failure: str = ""  # what a Python-hosted stage raised, if one stopped the run

    # views the metrics and the recorder read
    @property
    def idx(self) -> PlantIndex:
        return self.w.idx

    @property
    def log(self):
        return self.w.log

    @property
    def leader_pos(self) -> np.ndarray:
        return self.w.leader_pos

    @property
    def leader_vel(self) -> np.ndarray:
        return self.w.leader_vel

    @property
    def sat_count(self) -> np.ndarray:
        return self.w.sat_count

    @property
    def compiled(self) -> bool:
        return self.plan.compiled


def scene_phase(n: int, phase: Callable[[str], None] | None) -> Callable[[int, int], None] | None:
    """For a scene of at least ``run_budget.LARGE_N`` agents, what ``phase`` shows while it builds (every 1 %)."""
    if phase is None or n < run_budget.LARGE_N:
        return None
    every = max(1, n // 100)

    def tell(i: int, total: int) -> None:
        if i == total:
            phase(f"compiling the MuJoCo model of {total} agents …")
        elif i % every == 0:
            phase(f"building the scene: {i}/{total} agents ({100 * i // total} %)")

    return tell


def prepare(sc: Scenario, controller: Controller | None, disturbance: dist_mod.Disturbance | None,
            scene_progress: Callable[[int, int], None] | None = None) -> PreparedRun:
    """Build and validate one run (scene, controller, disturbances, buffers, the compiled plan).

    ``scene_progress(i, n)`` as the scene's agents are composed (``quavmj.physics.scene.build_scene``).

    Public for the layers that step a run themselves (``quavmj.envs``): ``chunk_inputs`` gives a
    chunk's precomputed inputs and ``loop_args`` the compiled loop's arguments after the indices.
    """
    n, steps, h = sc.n, sc.steps, sc.physics.timestep
    scene = build_scene(scene_config(sc), scene_progress)
    # Let non-finite accelerations reach our envelope check instead of MuJoCo's silent reset.
    scene.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    dist = disturbance if disturbance is not None else build_disturbance(sc)
    if controller is not None:
        check_protocol(controller, type(controller).__name__, path="controller")
    ctrl = controller if controller is not None else build_controller(sc)
    if ctrl.n != n:
        raise ValueError(f"controller: built for {ctrl.n} agents, the scenario has {n}")
    channel = getattr(ctrl, "neighbour_channel", None)  # before the big arrays, every buffer counted
    run_budget.check(sc, int(ctrl.signals.shape[1]), len(binding.loops(ctrl)),
                     0 if channel is None else len(channel.indices), binding.control_every(ctrl, h, steps))

    t = np.arange(steps) * h
    leader_pos, leader_vel, leader_acc = leader_mod.evaluate_all(sc.leader, np.arange(steps + 1) * h)
    every, loops = binding.control_every(ctrl, h, steps), binding.loops(ctrl)
    per_step = bool(getattr(dist, "python_only", False))
    # A per-step disturbance's __call__ already includes its drag: the loop must not add it again.
    drag = None if per_step else getattr(dist, "drag", None)
    zeros = np.zeros((n, 3))
    idx = PlantIndex(
        qpos_adr=scene.qpos_adr.astype(np.int64),
        qvel_adr=scene.qvel_adr.astype(np.int64),
        body_id=scene.body_id.astype(np.int64),
        ctrl_adr=scene.ctrl_adr.astype(np.int64),
        mass=np.ascontiguousarray(scene.mass, dtype=float),
        inertia=np.ascontiguousarray(scene.inertia, dtype=float),
        thrust_max=np.ascontiguousarray(scene.thrust_max, dtype=float),
        torque_max=np.ascontiguousarray(scene.torque_max, dtype=float),
        offsets=np.ascontiguousarray(np.asarray(sc.agents.offsets, dtype=float)),
        drag_lin=zeros if drag is None else np.ascontiguousarray(drag.c1, dtype=float),
        drag_quad=zeros.copy() if drag is None else np.ascontiguousarray(drag.c2, dtype=float),
    )
    s = sc.safety
    d = scene.data
    no_chunk = np.zeros((0, n, 3))
    w = StepData.build(
        h=float(h), mj=MjArrays(d.qpos, d.qvel, d.ctrl, d.xfrc_applied, d.userdata),
        wrench_mode=bool(scene.wrench_mode), idx=idx, buf=make_buffers(n),
        leader_pos=leader_pos, leader_vel=leader_vel, leader_acc=leader_acc,
        chunk=ChunkInputs(np.zeros(1, np.int64), no_chunk, no_chunk, no_chunk), control_every=every,
        signals=ctrl.signals, transmitted=binding.transmitted(ctrl, n, len(loops)), sent=np.zeros((n, len(loops)), np.int64),
        log=make_log(-(-steps // sc.output.log_every), n, ctrl.signals.shape[1], len(loops)),
        log_every=int(sc.output.log_every),
        env=Envelope(float(s.max_distance), float(s.max_speed), float(s.max_tilt), float(s.max_rate)),
        sat_count=np.zeros(n, np.int64), stop=np.full(2, -1, np.int64),
    )  # fmt: skip

    chosen = pipeline.select(sc)  # the declared stages this scenario enables
    w = w.rewired(tuple(f for st in chosen for f in st.writes))

    # Initial state, then the controller's own checks (constraints at t = 0, Sigma_d(0)). A stage's
    # own observation arrays start from the exact state (what the controller's reset is given).
    stages.read_state(0, w)
    for alias in {f for st in chosen for f in st.writes}:
        getattr(w, alias)[...] = getattr(w, alias.split("_", 1)[1])
    try:
        ctrl.reset(0.0, binding.observation(w, 0), binding.airframe(w, sc), float(h))
    except ValueError as err:
        raise ConfigError.within("initial state", str(err)) from None
    kernel = None if per_step else binding.kernel_of(ctrl)
    kargs = tuple(getattr(ctrl, "kernel_args", ())) if kernel is not None else ()
    commands = binding.commands(ctrl, sc)
    plan = pipeline.compile_plan(kernel, len(kargs), frozenset({"disturbances"} if per_step else ()), chosen,
                                 commands)
    name = type(ctrl).__name__ if controller is not None else getattr(sc.controller, "kind", "formation")
    # the loop's arguments, read-only arrays copied: one compiled signature per pipeline (loop_types)
    run = PreparedRun(sc, scene, ctrl, dist, writable(w), plan, (), writable(kargs), t, per_step, name)
    run.states = writable(tuple(make(run) for make in plan.state_factories))
    return run


def _hosted(r: PreparedRun, w: StepData) -> dict[str, Callable[[int], int | None]]:
    """The stages a run hosts in Python (``pipeline.run_python``)."""
    out: dict[str, Callable[[int], int | None]] = {}
    ctrl, b, h = r.controller, w.buf, r.sc.physics.timestep
    if r.plan.compiled:
        return out
    every = w.control_every
    commanded = w.rotor_cmd if binding.commands(ctrl, r.sc) == "rotors" else w.thrust

    def control(k: int) -> int:
        if k % every == 0:  # between calls the outputs are held (zero-order hold)
            try:
                ctrl.step(k, k * h, binding.observation(w, k), commanded, w.torque)
            except Exception as err:  # the user's code: stop here, keep what is computed, say what
                first = str(err).splitlines()[0] if str(err) else ""
                r.failure = f"controller {r.controller_name} failed at t = {k * h:.3f} s: {type(err).__name__}: {first}"
                return envelope.CONTROLLER_ERROR
        return 0

    out["control"] = control
    if r.per_step_disturbance:
        def disturbances(k: int) -> int:
            # a user's callable: evaluated now, into this step's row, then the compiled stage
            D1, D2 = r.disturbance(k * h, b)
            j = k - w.chunk_first[0]
            w.chunk_D1[j], w.chunk_D2[j] = D1, D2
            return stages.disturbances(k, w)

        out["disturbances"] = disturbances
    return out


def chunk_inputs(r: PreparedRun, k0: int, k1: int) -> ChunkInputs:
    """The chunk's disturbances and wind, precomputed (a per-step disturbance fills its rows later)."""
    first = np.array([k0], np.int64)
    if r.per_step_disturbance:
        rows = np.zeros((k1 - k0, r.sc.n, 3))
        return ChunkInputs(first, rows, rows.copy(), rows.copy())
    tk = r.t[k0:k1]
    D1, D2 = r.disturbance.time_series(tk)
    wind = r.disturbance.wind_velocity(tk)
    D1, D2, wind = (np.ascontiguousarray(a, dtype=float) for a in (D1, D2, wind))
    return ChunkInputs(first, D1, D2, wind)


def loop_args(r: PreparedRun, m_ptr: int, d_ptr: int) -> tuple:
    """The arguments of the compiled loop (and of each compiled segment) after the step indices."""
    return (r.w, mj_step_c(), m_ptr, d_ptr, *r.states, *r.kernel_args)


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
                done, code = pipeline.run_python(r.plan, k0, k1, args, _hosted(r, r.w))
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
    recorder = _recorder(r, out / "recording.rrd") if out is not None and sc.output.record else None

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
    summary = _insert_after(summary, "real_time_factor", compile_s=compile_s)
    if recording_s is not None:
        summary["recording_finish_s"] = recording_s
    if recording_error is not None:  # the mark that lets the same command run again (run_lock.killed_run_only)
        summary["recording_failed"] = str(recording_error).splitlines()[0] if str(recording_error) else "failed"
    if status == "ok" and sc.safety.strict and not summary["constraints_held"]:
        first = min(
            ((a["first_violation_s"][g], a["agent"], g) for a in summary["agents"] for g in GROUP_STATE
             if a["first_violation_s"][g] is not None),
        )  # fmt: skip
        status = "violated"
        message = f"constraint violated at t = {first[0]:.3f} s: agent {first[1]} group {first[2]}"
        summary["status"], summary["message"] = status, message
    summary["units"] = units_table(summary)
    events = measure_stage.events(r, metrics.measured(r), k_end)
    events.update(_stage_events(r, k_end))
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


def _insert_after(summary: dict[str, Any], key: str, **more: Any) -> dict[str, Any]:
    """``summary`` with ``more`` right after ``key`` (summary.json reads in the order it is written)."""
    out: dict[str, Any] = {}
    for k, v in summary.items():
        out[k] = v
        if k == key:
            out.update(more)
    out.update({k: v for k, v in more.items() if k not in out})
    return out


def _stage_events(r: PreparedRun, k_end: int | None = None) -> dict[str, np.ndarray]:
    """The enabled stages' full-rate arrays (a report module's ``events``: each lost packet at its
    step), rows ``[0, k_end)``; without ``k_end`` every step's row, filled as the run steps."""
    out: dict[str, np.ndarray] = {}
    for stage, state in r.plan.with_states(r.states):
        fn = getattr(importlib.import_module(stage.report), "events", None) if stage.report else None
        if fn is not None:
            out.update(fn(r, state, r.sc.steps if k_end is None else k_end))
    return out


def _recorder(r: PreparedRun, path: Path) -> BackgroundRecorder:
    """The recording, written while the run steps (see quavmj.outputs.rerun.writer_thread)."""
    from quavmj.outputs.rerun.recorder import Recorder
    from quavmj.outputs.rerun.writer_thread import BackgroundRecorder

    sc = r.sc
    every = sc.output.log_every
    leader = r.leader_pos[::200]  # where the formation will be: all the camera needs
    ref = leader[:, None, :] + r.idx.offsets[None]
    transmit = metrics.measured(r).transmit  # every step's flags: the rows handed over are complete
    lost = _stage_events(r)  # views of the stages' every-step loss flags, filled as the loop steps
    loops = tuple(getattr(r.controller, "loops", ()))
    rec = Recorder(path, sc.n, decimation=sc.output.record_every, row_dt=every * sc.physics.timestep,
                   settle_s=min(sc.output.settle_s, sc.duration / 2),  # the settled views, as summary's settle_s_used
                   camera_points=np.concatenate([ref.reshape(-1, 3), leader]), steps_per_row=every,
                   control_hz=1.0 / (r.w.control_every * sc.physics.timestep),
                   transmissions=lambda k0, k1: {**{f"transmit_{loop}": transmit[k0:k1, :, j] for j, loop in enumerate(loops)},
                                                 **{k: v[k0:k1] for k, v in lost.items()}})
    return BackgroundRecorder(rec, lambda r0, r1: metrics.series(r, r0, r1), total_rows=r.log.pos.shape[0])


def write_outputs(result: Result, *, recording: bool = True, control_every: int = 1) -> None:
    """Write a Result's files into ``result.out_dir``, each atomically.

    With ``recording`` (and ``output.record``) the recording is written from the series, beside
    the npz (both spend most of their time outside the GIL); ``run`` writes it while it steps
    instead. summary.json comes last, as the mark of a complete run.
    """
    from concurrent.futures import ThreadPoolExecutor

    out = result.out_dir
    sc = result.scenario
    write_atomic(out / "scenario.toml", dump_scenario(sc))
    with ThreadPoolExecutor(max_workers=2) as pool:
        jobs = [pool.submit(write_npz_atomic, out / "timeseries.npz", {**result.series, **result.events})]
        if sc.output.record and recording:
            from quavmj.outputs.rerun.recorder import write_recording

            jobs.append(pool.submit(write_recording, out / "recording.rrd", result.series, decimation=sc.output.record_every,
                                    settle_s=min(sc.output.settle_s, sc.duration / 2),
                                    steps_per_row=sc.output.log_every, events=result.events))
        if sc.output.mcap:  # quavmj.outputs.mcap: the run as ROS 2 messages, from the same arrays
            from quavmj.outputs.mcap.export import MCAP_NAME, write_result

            jobs.append(pool.submit(write_result, result, out / MCAP_NAME, control_every))
        for job in jobs:
            job.result()
    write_atomic(out / "summary.json", json.dumps(result.summary, indent=2, allow_nan=False) + "\n")
