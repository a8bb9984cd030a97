"""A run prepared: everything one run allocates (scene, controller, stage states, log), built and validated
before the first step, and the per-chunk inputs and loop arguments the compiled loop is called with."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np

from quavmj.config.controller_kinds import check_protocol
from quavmj.config.scenario import Scenario
from quavmj.config.schema import ConfigError
from quavmj.controllers.interface import Controller
from quavmj.physics import disturbances as dist_mod
from quavmj.physics import leader as leader_mod
from quavmj.physics.mjlib import mj_step_c
from quavmj.physics.scene import Scene, build_scene
from quavmj.simulation import controller_binding as binding
from quavmj.simulation import envelope, pipeline, run_budget
from quavmj.simulation.buffers import ChunkInputs, Envelope, MjArrays, PlantIndex, StepData, make_buffers, make_log
from quavmj.simulation.compose import build_controller, build_disturbance
from quavmj.simulation.loop_types import writable
from quavmj.simulation.scenario_scene import scene_config
from quavmj.simulation.stages import core as stages

#: Steps per call of the loop: progress, Ctrl-C and disturbance refills happen between chunks.
CHUNK = 1000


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
        """The plant's per-agent addresses and parameters."""
        return self.w.idx

    @property
    def log(self):
        """The logged rows (``Log``)."""
        return self.w.log

    @property
    def leader_pos(self) -> np.ndarray:
        """The leader's position over the run, ``(steps+1, 3)`` m."""
        return self.w.leader_pos

    @property
    def leader_vel(self) -> np.ndarray:
        """The leader's velocity over the run, ``(steps+1, 3)`` m/s."""
        return self.w.leader_vel

    @property
    def sat_count(self) -> np.ndarray:
        """Steps on which each agent's command was clipped, ``(N,)``."""
        return self.w.sat_count

    @property
    def compiled(self) -> bool:
        """Whether the whole step runs compiled (see :attr:`Plan.compiled`)."""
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
    )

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


def hosted_stages(r: PreparedRun, w: StepData) -> dict[str, Callable[[int], int | None]]:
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


