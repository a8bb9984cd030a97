"""Timing of the plant's per-step path (rows (a) and (b) of ``quavmj bench``); importable, the CLI wraps it.

* :func:`bench_physics`: bare ``mj_step`` of the scene, row (a);
* :func:`bench_io`: ``mj_step`` + state read-out + disturbance evaluation + command and
  disturbance writes through the compiled kernels, row (b), with the loop the runner uses:
  state-free disturbances precomputed for chunks of 1000 steps (``time_series``), drag per step;
* :func:`bench_startup`: scene build + compile + first step, and the first (JIT-cache) kernel calls.

Every figure is the median over ``repeats`` runs with the spread (min, max); microseconds per step
and real-time factor ``h / wall-per-step``. Benchmarks, never timed tests.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from quavmj.physics.actuation import apply_kernel
from quavmj.physics.disturbances import PAPER_A1, PAPER_A2, PAPER_W1, PAPER_W2, Disturbance, PaperSinusoids
from quavmj.physics.scene import build_scene
from quavmj.physics.scene_config import SceneConfig
from quavmj.physics.state import PlantState, read_state_kernel
from quavmj.physics.wind import DrydenWind, drag_kernel

__all__ = ["bench_physics", "bench_io", "bench_startup", "default_steps", "paper_disturbance"]

CHUNK = 1000


def default_steps(n: int) -> int:
    """Enough steps for ~0.1-1 s per repeat: 20,000 at N = 4 down to ~300 at N = 256."""
    return int(np.clip(80_000 // n, 300, 20_000))


def paper_disturbance(n: int) -> PaperSinusoids:
    """The controllers/README.md §3 sinusoids, the 4-agent table repeated for ``n`` agents."""
    rows = np.arange(n) % 4
    return PaperSinusoids(*(np.asarray(x)[rows] for x in (PAPER_A1, PAPER_W1, PAPER_A2, PAPER_W2)))


def _summary(samples: list[float], steps: int, h: float, **info) -> dict:
    us = np.array(samples) / steps * 1e6
    med = float(np.median(us))
    return {
        **info,
        "steps": steps,
        "repeats": len(samples),
        "us_per_step": med,
        "us_per_step_min": float(us.min()),
        "us_per_step_max": float(us.max()),
        "real_time_factor": h * 1e6 / med,
    }


def _scene(n: int, integrator: str, actuation: str):
    # the scene the runner steps: no visual geoms (see SceneConfig.visuals)
    return build_scene(SceneConfig(n_agents=n, integrator=integrator, actuation=actuation, visuals=False))


def bench_physics(
    n: int,
    integrator: str = "RK4",
    actuation: str = "actuators",
    steps: int | None = None,
    repeats: int = 5,
    *,
    xfrc: bool = False,
) -> dict:
    """Row (a): a Python loop of bare ``mj_step`` (hover thrust set once), µs per step.

    ``xfrc=True`` also holds a constant non-zero disturbance wrench in ``xfrc_applied``: MuJoCo
    itself then spends ~3 µs more per RK4 step at N = 4 applying it, work that row (b) includes.
    """
    steps = default_steps(n) if steps is None else steps
    scene = _scene(n, integrator, actuation)
    m, d = scene.model, scene.data
    samples = []
    for _ in range(repeats):
        scene.reset()
        hover = scene.mass * scene.config.gravity
        if scene.wrench_mode:  # level hover: a constant world z force, no per-stage callback needed
            d.qfrc_applied[scene.qvel_adr + 2] = hover
        else:
            d.ctrl[scene.ctrl_adr] = hover
        if xfrc:
            d.xfrc_applied[scene.body_id] += [0.1, 0.2, 0.3, 0.01, 0.02, 0.03]
        step = mujoco.mj_step
        t0 = time.perf_counter()
        for _ in range(steps):
            step(m, d)
        samples.append(time.perf_counter() - t0)
    return _summary(
        samples, steps, scene.h, row="physics", n=n, integrator=integrator, actuation=actuation, xfrc=xfrc
    )


def bench_io(
    n: int,
    integrator: str = "RK4",
    actuation: str = "actuators",
    steps: int | None = None,
    repeats: int = 5,
    *,
    disturbance: Disturbance | None = None,
    wind: bool = False,
) -> dict:
    """Row (b): ``mj_step`` + read_state + disturbance evaluation + apply (hover commands).

    ``disturbance`` defaults to the paper's sinusoids (repeated for ``n`` agents); ``wind=True`` adds
    seeded Dryden turbulence with drag (drag evaluated per step with :func:`drag_kernel`).
    """
    steps = default_steps(n) if steps is None else steps
    scene = _scene(n, integrator, actuation)
    dist = paper_disturbance(n) if disturbance is None else disturbance
    if wind:
        dist = dist + DrydenWind(mean=[3.0, 0.0, 0.0], seed=0, n=n)
    if dist.python_only:
        raise ValueError("bench_io: python-only disturbances are not on the fast path")
    drag = dist.drag
    m, d, h = scene.model, scene.data, scene.h
    s = PlantState.empty(n)
    thrust = scene.mass * scene.config.gravity
    torque = np.zeros((n, 3))
    clipped = np.zeros(n, dtype=np.bool_)
    D1 = np.empty((n, 3))
    # Views of MjData's arrays fetched once: each attribute access builds a new ndarray object,
    # which costs ~1 us per kernel call in numba's argument dispatch.
    qpos, qvel, ctrl, xfrc, userdata = d.qpos, d.qvel, d.ctrl, d.xfrc_applied, d.userdata
    qpos_adr, qvel_adr, body_id, ctrl_adr = scene.qpos_adr, scene.qvel_adr, scene.body_id, scene.ctrl_adr
    mass, inertia, tmax, taumax = scene.mass, scene.inertia, scene.thrust_max, scene.torque_max
    pos, vel, quat, R, euler, omega = s.pos, s.vel, s.quat, s.R, s.euler, s.omega
    wrench = scene.wrench_mode
    samples = []
    for _ in range(repeats):
        scene.reset()
        step = mujoco.mj_step
        t0 = time.perf_counter()
        for k in range(steps):
            j = k % CHUNK
            if j == 0:  # state-free part for the next chunk of steps
                t_chunk = (k + np.arange(CHUNK)) * h
                D1s, D2s = dist.time_series(t_chunk)
                winds = dist.wind_velocity(t_chunk) if drag is not None else None
            read_state_kernel(qpos, qvel, qpos_adr, qvel_adr, pos, vel, quat, R, euler, omega)
            if drag is not None:
                D1[:] = D1s[j]
                drag_kernel(vel, winds[j], drag.c1, drag.c2, drag.mass, D1)
                d1 = D1
            else:
                d1 = D1s[j]
            apply_kernel(
                ctrl, xfrc, userdata, body_id, qvel_adr, ctrl_adr, R, mass, inertia, thrust, torque, tmax,
                taumax, d1, D2s[j], wrench, clipped,
            )
            step(m, d)
        samples.append(time.perf_counter() - t0)
    return _summary(
        samples, steps, h, row="physics+io", n=n, integrator=integrator, actuation=actuation,
        wind=wind,
    )


def bench_startup(n: int = 4, integrator: str = "RK4", actuation: str = "actuators") -> dict:
    """Seconds for build + compile + first step, and for the first calls of the kernels
    (numba compiles on first use in a fresh cache, loads from ``__pycache__`` afterwards)."""
    t0 = time.perf_counter()
    scene = _scene(n, integrator, actuation)
    mujoco.mj_step(scene.model, scene.data)
    t1 = time.perf_counter()
    s = PlantState.empty(n)
    d = scene.data
    read_state_kernel(d.qpos, d.qvel, scene.qpos_adr, scene.qvel_adr, s.pos, s.vel, s.quat, s.R, s.euler, s.omega)
    apply_kernel(d.ctrl, d.xfrc_applied, d.userdata, scene.body_id, scene.qvel_adr, scene.ctrl_adr, s.R,
                 scene.mass, scene.inertia, np.zeros(n), np.zeros((n, 3)), scene.thrust_max, scene.torque_max,
                 np.zeros((n, 3)), np.zeros((n, 3)), scene.wrench_mode, np.zeros(n, dtype=np.bool_))
    t2 = time.perf_counter()
    return {"row": "startup", "n": n, "build_compile_first_step_s": t1 - t0, "first_kernel_calls_s": t2 - t1}


if __name__ == "__main__":  # a quick table; the CLI (`quavmj bench`) is the real entry point
    print(bench_startup())
    for n in (4, 16, 64, 256):
        for actuation in ("actuators", "wrench"):
            a = bench_physics(n, actuation=actuation)
            b = bench_io(n, actuation=actuation)
            print(f"N={n:4d} {actuation:9s} physics {a['us_per_step']:9.1f} us  "
                  f"(+io) {b['us_per_step']:9.1f} us  [{b['us_per_step_min']:.1f}-{b['us_per_step_max']:.1f}]  "
                  f"io {b['us_per_step'] - a['us_per_step']:6.1f} us  RT {b['real_time_factor']:6.1f}x")
