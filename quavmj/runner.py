"""Closed-loop runs: a Scenario in, a Result (and optionally a run directory) out.

``run`` is the one Python entry point that the CLI, the tests, the paper
reproduction and the sweeps all use. It builds the MuJoCo scene, the
disturbances and the controller from the scenario, steps the pipeline of spec
section 11 at the physics rate, and turns the logs into the arrays and metrics
of conventions.md ("What a run writes").

Two loops run the same sequence of kernels:

* the compiled loop (``quavmj.loop.run_chunk``), used whenever the controller
  has a compiled ``kernel`` and every disturbance term can be precomputed;
* the Python loop (:func:`_python_chunk`), for any other controller or a
  user's per-step disturbance callable.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import mujoco
import numpy as np

from quavmj import __version__
from quavmj import disturbances as dist_mod
from quavmj import loop as loop_mod
from quavmj import stage_forces
from quavmj import trajectory
from quavmj.controllers.interface import Controller, Observation
from quavmj.files import check_out_dir, prepare_out_dir, write_atomic, write_npz_atomic
from quavmj.memory import log_zeros
from quavmj.mjlib import mj_step_c, pointers
from quavmj.scenario import Scenario, dump_scenario, load_scenario
from quavmj.schema import ConfigError
from quavmj.scene import Scene, SceneConfig, build_scene
from quavmj.state import read_state_kernel
from quavmj.compose import build_constraints, build_controller, build_disturbance

if TYPE_CHECKING:  # rerun is imported only by a run that records (start-up time)
    from quavmj.recorder_thread import BackgroundRecorder

__all__ = ["Result", "run", "write_outputs", "CHUNK"]

#: Steps per compiled call: progress, Ctrl-C and disturbance refills happen between chunks.
CHUNK = 1000

INTERRUPTED = -1  # _step_all's code for Ctrl-C between chunks

GROUP_STATE = {"p1": "pos", "p2": "vel", "att1": "euler", "att2": "omega"}


@dataclass
class Result:
    """What a run produced.

    Attributes:
        scenario: the resolved scenario.
        status: ``"ok"``, ``"diverged"`` (the state left the plausibility envelope or became
            non-finite: the series stop there) or ``"violated"`` (a constraint was crossed and
            ``safety.strict`` asked for that to be fatal).
        message: one line saying what happened (empty when ok).
        series: the arrays of ``timeseries.npz``.
        summary: the content of ``summary.json``.
        out_dir: where the files were written, if anywhere.
    """

    scenario: Scenario
    status: str
    message: str
    series: dict[str, np.ndarray]
    summary: dict[str, Any]
    out_dir: Path | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"


# --------------------------------------------------------------------------------------------


def _scene_config(sc: Scenario) -> SceneConfig:
    n = sc.n
    ag, af = sc.agents, sc.airframe
    actuation = sc.physics.actuation
    if actuation == "auto":
        actuation = "wrench" if n > sc.physics.auto_wrench_above else "actuators"
    offsets = np.asarray(ag.offsets, dtype=float)
    return SceneConfig(
        n_agents=n,
        init_pos=offsets if ag.init_pos is None else np.broadcast_to(np.asarray(ag.init_pos, float), (n, 3)),
        init_euler=None if ag.init_euler is None else np.broadcast_to(np.asarray(ag.init_euler, float), (n, 3)),
        init_vel=None if ag.init_vel is None else np.broadcast_to(np.asarray(ag.init_vel, float), (n, 3)),
        init_omega=None if ag.init_omega is None else np.broadcast_to(np.asarray(ag.init_omega, float), (n, 3)),
        mass=np.full(n, af.mass) if ag.mass is None else np.broadcast_to(np.asarray(ag.mass, float), (n,)),
        inertia=np.broadcast_to(np.asarray(af.inertia if ag.inertia is None else ag.inertia, float), (n, 3)),
        thrust_max=np.full(n, af.thrust_max),
        torque_max=np.broadcast_to(np.asarray(af.torque_max, float), (n, 3)),
        integrator=sc.physics.integrator,
        timestep=sc.physics.timestep,
        gravity=sc.physics.gravity,
        fluid=sc.physics.fluid,
        actuation=actuation,
        visuals=sc.physics.visual_geoms,
    )


@dataclass
class _Run:
    """Everything one run allocates, built and validated before the first step."""

    sc: Scenario
    scene: Scene
    controller: Controller
    disturbance: dist_mod.Disturbance
    idx: loop_mod.PlantIndex
    buf: loop_mod.Buffers
    log: loop_mod.Log
    env: loop_mod.Envelope
    t: np.ndarray  # (steps,) step start times
    leader_pos: np.ndarray  # (steps + 1, 3)
    leader_vel: np.ndarray
    sat_count: np.ndarray  # (N,) int64
    compiled: bool


def _prepare(sc: Scenario, controller: Controller | None, disturbance: dist_mod.Disturbance | None) -> _Run:
    n, steps, h = sc.n, sc.steps, sc.physics.timestep
    scene = build_scene(_scene_config(sc))
    # Let non-finite accelerations reach our envelope check instead of MuJoCo's silent reset.
    scene.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    dist = disturbance if disturbance is not None else build_disturbance(sc)
    ctrl = controller if controller is not None else build_controller(sc)
    if ctrl.n != n:
        raise ValueError(f"controller: built for {ctrl.n} agents, the scenario has {n}")

    t = np.arange(steps) * h
    leader_pos, leader_vel = trajectory.evaluate(sc.leader, np.arange(steps + 1) * h)
    # A per-step disturbance's __call__ already includes its drag: the loop must not add it again.
    drag = None if getattr(dist, "python_only", False) else getattr(dist, "drag", None)
    zeros = np.zeros((n, 3))
    idx = loop_mod.PlantIndex(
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
    buf = loop_mod.Buffers(
        pos=np.zeros((n, 3)), vel=np.zeros((n, 3)), quat=np.zeros((n, 4)), R=np.zeros((n, 3, 3)),
        euler=np.zeros((n, 3)), omega=np.zeros((n, 3)), thrust=np.zeros(n), torque=np.zeros((n, 3)),
        D1=np.zeros((n, 3)), D2=np.zeros((n, 3)), clipped=np.zeros(n, dtype=np.bool_),
    )  # fmt: skip
    rows = -(-steps // sc.output.log_every)
    S = ctrl.signals.shape[1]
    log = loop_mod.Log(
        pos=log_zeros((rows, n, 3)), vel=log_zeros((rows, n, 3)), quat=log_zeros((rows, n, 4)),
        euler=log_zeros((rows, n, 3)), omega=log_zeros((rows, n, 3)), thrust=log_zeros((rows, n)),
        torque=log_zeros((rows, n, 3)), dist_true_p=log_zeros((rows, n, 3)), dist_true_att=log_zeros((rows, n, 3)),
        clipped=log_zeros((rows, n), dtype=np.bool_), signals=log_zeros((rows, n, S)),
    )  # fmt: skip
    s = sc.safety
    env = loop_mod.Envelope(float(s.max_distance), float(s.max_speed), float(s.max_tilt), float(s.max_rate))

    # Initial state, then the controller's own checks (constraints at t = 0, Sigma_d(0)).
    d = scene.data
    read_state_kernel(d.qpos, d.qvel, idx.qpos_adr, idx.qvel_adr, buf.pos, buf.vel, buf.quat, buf.R, buf.euler, buf.omega)
    try:
        ctrl.reset(0.0, Observation(buf.pos, buf.vel, buf.euler, buf.omega, leader_pos[0], leader_vel[0]))
    except ValueError as err:
        raise ConfigError("initial state", str(err)) from None
    compiled = getattr(ctrl, "kernel", None) is not None and not getattr(dist, "python_only", False)
    return _Run(sc, scene, ctrl, dist, idx, buf, log, env, t, leader_pos, leader_vel, np.zeros(n, np.int64), compiled)


def _python_chunk(r: _Run, k0: int, k1: int, D1_time, D2_time, wind) -> tuple[int, int, int, int]:
    """The Python-driven twin of ``loop.run_chunk`` (same kernels, same order)."""
    m, d = r.scene.model, r.scene.data
    idx, buf, h = r.idx, r.buf, r.sc.physics.timestep
    every = r.sc.output.log_every
    per_step = getattr(r.disturbance, "python_only", False)
    for k in range(k0, k1):
        t = k * h
        code, agent, what = loop_mod.before_control(k, d.qpos, d.qvel, idx, buf, r.leader_pos, r.env)
        if code != loop_mod.OK:
            return k, code, agent, what
        obs = Observation(buf.pos, buf.vel, buf.euler, buf.omega, r.leader_pos[k], r.leader_vel[k])
        r.controller.step(k, t, obs, buf.thrust, buf.torque)
        if per_step:  # a user's callable: evaluate it now, then apply it as a one-row chunk
            D1, D2 = r.disturbance(t, buf)
            D1_time, D2_time, wind, j = D1[None], D2[None], np.zeros((1, r.sc.n, 3)), 0
        else:
            j = k - k0
        loop_mod.after_control(k, j, d.ctrl, d.xfrc_applied, d.userdata, idx, buf, D1_time, D2_time, wind,
                               r.scene.wrench_mode, r.controller.signals, r.log, every, r.sat_count)  # fmt: skip
        mujoco.mj_step(m, d)
    return k1, loop_mod.OK, -1, -1


def _step_all(r: _Run, progress: Callable[[int], None] | None, recorder: BackgroundRecorder | None = None) -> tuple[int, int, int, int]:
    """Run every step in chunks; returns (k_end, code, agent, quantity). After each chunk the
    rows it logged are handed to ``recorder``, which writes them while the next chunk steps."""
    steps, every = r.sc.steps, r.sc.output.log_every
    if r.scene.wrench_mode:  # the commands reach MuJoCo only through it (quavmj.stage_forces)
        stage_forces.install()
    m_ptr, d_ptr = pointers(r.scene.model, r.scene.data)
    step_fn = mj_step_c()
    kernel = getattr(r.controller, "kernel", None)
    kargs = getattr(r.controller, "kernel_args", ())
    done = 0
    try:
        for k0 in range(0, steps, CHUNK):
            out = _one_chunk(r, k0, min(steps, k0 + CHUNK), step_fn, m_ptr, d_ptr, kernel, kargs, recorder)
            done = out[0]
            if recorder is not None:
                recorder.feed(-(-done // every))
            if progress is not None:
                progress(out[0] - k0)
            if out[1] != loop_mod.OK:
                return out
    except KeyboardInterrupt:  # between chunks: keep what is computed, say so
        return done, INTERRUPTED, -1, -1
    return steps, loop_mod.OK, -1, -1


def _one_chunk(r: _Run, k0: int, k1: int, step_fn, m_ptr: int, d_ptr: int, kernel, kargs,
               recorder: BackgroundRecorder | None = None) -> tuple[int, int, int, int]:
    """Steps ``[k0, k1)``: precompute the chunk's disturbances, then the compiled or Python loop
    (the compiled one releases the GIL: ``recorder`` writes meanwhile)."""
    sc, d = r.sc, r.scene.data
    h = sc.physics.timestep
    D1_time = D2_time = wind = None
    if not getattr(r.disturbance, "python_only", False):
        tk = r.t[k0:k1]
        D1_time, D2_time = r.disturbance.time_series(tk)
        wind = r.disturbance.wind_velocity(tk)
        D1_time, D2_time, wind = (np.ascontiguousarray(a, dtype=float) for a in (D1_time, D2_time, wind))
    if not r.compiled:
        return _python_chunk(r, k0, k1, D1_time, D2_time, wind)
    common = (k0, k1, k0, h, step_fn, m_ptr, d_ptr, d.qpos, d.qvel, d.ctrl, d.xfrc_applied, d.userdata, r.idx,
              r.buf, r.leader_pos, r.leader_vel, D1_time, D2_time, wind, r.scene.wrench_mode)  # fmt: skip
    tail = (kargs[0], kargs[1], r.controller.signals, r.log, sc.output.log_every, r.env, r.sat_count)
    builtin = _BUILTIN_KERNELS.get(kernel)
    if recorder is not None:
        recorder.stepping()
    if builtin is not None:
        return loop_mod.run_chunk_builtin(builtin, *common, *tail)
    return loop_mod.run_chunk(*common, kernel, *tail)


_BUILTIN_KERNELS = {loop_mod.formation_step: loop_mod.FORMATION, loop_mod.hover_kernel: loop_mod.HOVER}


# --------------------------------------------------------------------------------------------


def _series(r: _Run, r0: int, r1: int) -> dict[str, np.ndarray]:
    """Rows ``[r0, r1)`` of the run's arrays (views of the log where they can be)."""
    sc, log = r.sc, r.log
    every = sc.output.log_every
    ks = np.arange(r0, r1) * every
    t = ks * sc.physics.timestep
    leader = r.leader_pos[ks]
    offsets = r.idx.offsets
    out: dict[str, np.ndarray] = {
        "t": t,
        "pos": log.pos[r0:r1], "vel": log.vel[r0:r1], "euler": log.euler[r0:r1], "omega": log.omega[r0:r1],
        "quat": log.quat[r0:r1], "leader": leader, "leader_vel": r.leader_vel[ks],
        "ref_pos": leader[:, None, :] + offsets[None],
        "thrust": log.thrust[r0:r1], "torque": log.torque[r0:r1],
        "dist_true_p": log.dist_true_p[r0:r1], "dist_true_att": log.dist_true_att[r0:r1],
        "dist_force": log.dist_true_p[r0:r1] * r.idx.mass[None, :, None],
        "saturated": log.clipped[r0:r1],
    }  # fmt: skip
    layout = r.controller.signal_layout
    for name, sl in layout.items():
        block = log.signals[r0:r1, :, sl]
        # a controller signal never replaces a state or command array of the run
        key = name if name not in out else f"signal_{name}"
        out[key] = block[..., 0] if block.shape[-1] == 1 else block
    for name in ("trigger_p", "trigger_att"):
        if name in out:
            out[name] = out[name] > 0.5
    for name in ("dist_est_p", "dist_est_att"):  # a controller without observers
        out.setdefault(name, np.full_like(out["dist_true_p"], np.nan))
    bounds = build_constraints(sc).evaluate(t, leader, sc.n)
    for group, (lo, hi) in bounds.items():
        out[f"lo_{group}"] = lo
        out[f"hi_{group}"] = hi
    return {k: np.ascontiguousarray(v) for k, v in out.items()}


def _first_violation(series: dict[str, np.ndarray], group: str) -> tuple[np.ndarray, np.ndarray]:
    """Per agent: worst margin (min over time and axes) and the first time it is negative (NaN if never)."""
    x = series[GROUP_STATE[group]]
    margin = np.minimum(series[f"hi_{group}"] - x, x - series[f"lo_{group}"]).min(axis=2)  # (T, N)
    if margin.shape[0] == 0:
        n = x.shape[1]
        return np.full(n, np.nan), np.full(n, np.nan)
    bad = margin < 0
    first = np.where(bad.any(axis=0), series["t"][bad.argmax(axis=0)], np.nan)
    return margin.min(axis=0), first


def _summary(r: _Run, series, status: str, message: str, wall: float, k_end: int) -> dict[str, Any]:
    sc = r.sc
    n, h = sc.n, sc.physics.timestep
    t = series["t"]
    err = np.linalg.norm(series["pos"] - series["ref_pos"], axis=2)  # (T, N)
    late = t >= sc.output.settle_s
    counts = r.controller.counts() if hasattr(r.controller, "counts") else {}
    agents = []
    margins = {g: _first_violation(series, g) for g in GROUP_STATE}
    for i in range(n):
        e = err[late, i]
        agent = {
            "agent": i,
            "rms_track_err": float(np.sqrt(np.mean(e**2))) if e.size else None,
            "max_track_err": float(e.max()) if e.size else None,
            "min_margin": {g: _num(margins[g][0][i]) for g in GROUP_STATE},
            "first_violation_s": {g: _num(margins[g][1][i]) for g in GROUP_STATE},
            "triggers_p": int(counts["p"][i]) if "p" in counts else None,
            "triggers_att": int(counts["att"][i]) if "att" in counts else None,
            "saturated_steps": int(r.sat_count[i]),
            "steps": int(k_end),
        }
        agents.append(agent)
    violated = [(g, i) for g in GROUP_STATE for i in range(n) if not math.isnan(margins[g][1][i])]
    return {
        "status": status,
        "message": message,
        "scenario": sc.name,
        "n_agents": n,
        "steps": int(k_end),
        "sim_s": k_end * h,
        "wall_s": wall,
        "real_time_factor": (k_end * h / wall) if wall > 0 else None,
        "settle_s": sc.output.settle_s,
        "constraints_held": not violated,
        "saturated": bool(r.sat_count.any()),
        "seed": sc.seed,
        "loop": "compiled" if r.compiled else "python",
        "actuation": "wrench" if r.scene.wrench_mode else "actuators",
        "quavmj_version": __version__,
        "agents": agents,
    }


def _num(x: float) -> float | None:
    return None if (x is None or not np.isfinite(x)) else float(x)


def _divergence_message(k: int, code: int, agent: int, what: int, h: float) -> str:
    kind = "became non-finite" if code == loop_mod.NONFINITE else "left the plausibility envelope"
    return f"diverged at t = {k * h:.3f} s: agent {agent} {loop_mod.QUANTITIES[what]} {kind}"


def run(
    scenario: Scenario | str | Path | dict = "paper",
    *,
    overrides: dict[str, Any] | None = None,
    out_dir: str | Path | None = None,
    force: bool = False,
    progress: Callable[[int], None] | None = None,
    controller: Controller | None = None,
    disturbance: dist_mod.Disturbance | None = None,
) -> Result:
    """Run one scenario headless and return its Result (and write DIR/ files if ``out_dir``).

    Args:
        scenario: a Scenario, a built-in name (``"paper"``), a TOML path or a table.
        overrides: ``{"key.path": value}`` applied before validation (the CLI's ``--set``).
        out_dir: write ``scenario.toml``, ``timeseries.npz``, ``summary.json`` (and
            ``recording.rrd`` when ``output.record``, written while the loop steps) there, each
            atomically. An existing non-empty directory is refused unless ``force``.
        progress: called with the number of steps done after each chunk.
        controller: any object with the ``quavmj.controllers.interface.Controller`` protocol,
            instead of the scenario's formation controller.
        disturbance: a ``quavmj.disturbances.Disturbance`` instead of the scenario's terms.

    Raises:
        ConfigError / ValueError: bad input, before anything runs or is written.
    """
    sc = load_scenario(scenario, overrides)
    if out_dir is not None:
        check_out_dir(out_dir, force)
    r = _prepare(sc, controller, disturbance)
    out = prepare_out_dir(out_dir, force) if out_dir is not None else None
    recorder = _recorder(r, out / "recording.rrd") if out is not None and sc.output.record else None

    start = time.perf_counter()
    try:
        k_end, code, agent, what = _step_all(r, progress, recorder)
        wall = time.perf_counter() - start
        rows = -(-k_end // sc.output.log_every)
        series = _series(r, 0, rows)
    except BaseException:
        if recorder is not None:  # no half-written recording left behind
            recorder.abort()
        raise
    h = sc.physics.timestep
    recording_error, recording_s = None, None
    if recorder is not None:  # the rows of the last window and rerun's footer are left to write
        t0 = time.perf_counter()
        try:
            recorder.finish(rows, lambda r0, r1: {k: v[r0:r1] for k, v in series.items()})
        except Exception as err:  # the run's results are still written below
            recording_error = err
        recording_s = time.perf_counter() - t0
    status, message = "ok", ""
    if code == INTERRUPTED:
        status, message = "interrupted", f"interrupted at t = {k_end * h:.3f} s"
    elif code != loop_mod.OK:
        status, message = "diverged", _divergence_message(k_end, code, agent, what, h)
    summary = _summary(r, series, status, message, wall, k_end)
    if recording_s is not None:
        summary["recording_finish_s"] = recording_s
    if status == "ok" and sc.safety.strict and not summary["constraints_held"]:
        first = min(
            ((a["first_violation_s"][g], a["agent"], g) for a in summary["agents"] for g in GROUP_STATE
             if a["first_violation_s"][g] is not None),
        )  # fmt: skip
        status = "violated"
        message = f"constraint violated at t = {first[0]:.3f} s: agent {first[1]} group {first[2]}"
        summary["status"], summary["message"] = status, message
    result = Result(sc, status, message, series, summary, out)
    if out is not None:
        write_outputs(result, recording=recorder is None)
    if recording_error is not None:
        raise RuntimeError(f"recording: {recording_error} (the run's other files are in {out})") from recording_error
    return result


def _recorder(r: _Run, path: Path) -> BackgroundRecorder:
    """The recording, written while the run steps (see quavmj.recorder_thread)."""
    from quavmj.recorder_thread import BackgroundRecorder
    from quavmj.recording import Recorder

    sc = r.sc
    every = sc.output.log_every
    leader = r.leader_pos[::200]  # where the formation will be: all the camera needs
    ref = leader[:, None, :] + r.idx.offsets[None]
    rec = Recorder(path, sc.n, decimation=sc.output.record_every, row_dt=every * sc.physics.timestep,
                   camera_points=np.concatenate([ref.reshape(-1, 3), leader]))
    return BackgroundRecorder(rec, lambda r0, r1: _series(r, r0, r1), total_rows=r.log.pos.shape[0])


def write_outputs(result: Result, *, recording: bool = True) -> None:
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
        jobs = [pool.submit(write_npz_atomic, out / "timeseries.npz", result.series)]
        if sc.output.record and recording:
            from quavmj.recording import write_recording

            jobs.append(pool.submit(write_recording, out / "recording.rrd", result.series, decimation=sc.output.record_every))
        for job in jobs:
            job.result()
    write_atomic(out / "summary.json", json.dumps(result.summary, indent=2, allow_nan=False) + "\n")
