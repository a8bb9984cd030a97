"""``quavmj bench``: the price of the controller over the physics floor, measured in one process.

Rows, per number of agents N:

(a) bare ``mj_step`` (Python loop, hover thrust set once)            -- quavmj.bench.plant_timing.bench_physics
(b) (a) + state read-out + disturbance evaluation + command and disturbance writes, driven the way
    the runner drives them: one compiled call per 1000-step chunk, with a trivial hover "controller"
    in the controller's place (plus the same I/O driven from Python, for reference: bench_io)
(c) the formation controller alone (controllers/README.md §11 steps 3-11), compiled, and one Python call of
    ``FormationController.step`` (what a Python loop would pay per step)
(d) the full closed loop: ``quavmj.run`` of the paper scenario (TGESO, TBLF, AETM; RK4; logging
    every step), wall time of the stepping only
(e) (d) with the rerun recording on (default decimation), written while the loop steps: the
    stepping plus what is left to write when it ends
(f) (d) with sensors and both network channels on (:data:`REALISM`: noise, latency, jitter,
    loss, path-loss range, a radio command link)
(g) the environment's steps per second (``FormationEnv.step``, 10 ms period, N = 4; a vector env of
    two processes) and the video renderer's frames per second, EGL and OSMesa
    (``quavmj.bench.env_timing``; ``--envs`` measures only these)

Every figure is the median of ``repeats`` with its (min, max) spread, in µs per physics step, with
the real-time factor ``h / (wall per step)``. A benchmark, never a timed test.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numba
import numpy as np

import quavmj
from quavmj.controllers.formation import formation_step
from quavmj.controllers.interface import Observation

__all__ = ["scenario_for", "bench_closed_loop", "bench_whole_run", "bench_controller", "bench_plant_compiled", "bench_startup_process",
           "run_bench"]

SIZES = (4, 16, 64, 256)
#: ``--quick``: the sizes the speed targets are stated for.
QUICK_SIZES = (4, 64)


def scenario_for(n: int, duration: float, **overrides: Any) -> dict:
    """The paper scenario for any N: N = 4 is the paper; otherwise a 2 m grid of offsets, the
    directed binary-tree graph, and the paper's disturbance table repeated over the agents."""
    from quavmj.physics.disturbances import PAPER_A1, PAPER_A2, PAPER_W1, PAPER_W2

    table: dict[str, Any] = {"duration": duration}
    if n != 4:
        side = int(np.ceil(np.sqrt(n)))
        i = np.arange(n)
        offsets = np.stack([2.0 * (i % side), 2.0 * (i // side), np.zeros(n)], axis=1)
        rows = i % 4
        table.update(
            agents={"n": n, "offsets": offsets.tolist()},
            graph={"kind": "tree"},
            disturbance=[{"kind": "sinusoids", "a1": np.asarray(PAPER_A1)[rows].tolist(),
                          "w1": np.asarray(PAPER_W1)[rows].tolist(), "a2": np.asarray(PAPER_A2)[rows].tolist(),
                          "w2": np.asarray(PAPER_W2)[rows].tolist()}],
        )
    for path, value in overrides.items():
        from quavmj.config.schema import replace_path

        replace_path(table, path, value)
    return table


def _stats(samples_us: list[float], h: float, **info) -> dict:
    us = np.asarray(samples_us)
    med = float(np.median(us))
    return {**info, "us_per_step": med, "us_min": float(us.min()), "us_max": float(us.max()),
            "repeats": len(us), "real_time_factor": h * 1e6 / med}


#: The closed-loop rows per controller: (label, controller.kind). The paper's is row (d) above.
CONTROLLER_ROWS = (
    ("SE(3) (compiled)", "se3"),
    ("PID (compiled)", "pid"),
    ("example PD (pure Python)", "quavmj.experiments.example_controller:PDFormation"),
)


#: Rows of rotor airframes (issue: rotors N = 4 >= 25x, N = 64 >= 4x, with downwash N = 64 >= 3x), flown
#: by the SE(3) baseline: the paper's controller does not survive the rotors' torque limits (docs/airframes.md).
AIRFRAME_SIZES = (4, 64)
AIRFRAME_ROWS = (
    ("ideal", {}),
    ("rotors (paper preset, 20 ms lag, mixer)", {"airframe.model": "rotors"}),
    ("rotors + downwash + drag", {"airframe.model": "rotors", "aerodynamics.downwash": True,
                                  "aerodynamics.rotor_drag": True}),
)


#: Row (f): the closed loop of (d) with sensors and both network channels on (issue 16): mocap noise
#: and latency, gyro noise, neighbour states with latency + jitter, Bernoulli loss and path-loss
#: range, commands over a radio with latency and loss. Chosen so that the paper's controller
#: keeps flying (a row that diverged would time a short run): the command latency is 2 ms.
REALISM = {
    "sensors.enabled": True, "sensors.mocap.sigma_pos": 5e-4, "sensors.mocap.sigma_att": 1e-3,
    "sensors.mocap.latency": 0.002, "sensors.imu.noise_density": 1e-4,
    "network.enabled": True, "network.neighbours.latency": 0.01, "network.neighbours.jitter": 0.002,
    "network.neighbours.jitter_dist": "uniform", "network.neighbours.loss.kind": "bernoulli",
    "network.neighbours.loss.p": 0.05, "network.neighbours.range.kind": "pathloss",
    "network.command_link": "radio", "network.commands.latency": 0.002, "network.commands.loss.kind": "bernoulli",
    "network.commands.loss.p": 0.05,
}


def bench_closed_loop(n: int, duration: float, repeats: int = 3, record: bool = False, **overrides) -> dict:
    """Rows (d) and (e): ``quavmj.run`` wall time per step, and with the recording on.

    (e) is the run as ``--record`` makes it: the recording is written while the loop steps
    (``quavmj.outputs.rerun.writer_thread``), so its cost is the slower stepping plus what is left to write
    when the loop ends (``summary["recording_finish_s"]``). Runs with and without the recording
    alternate; the overhead is the median over those pairs.
    """
    from quavmj.config.scenario import load_scenario

    sc = load_scenario(scenario_for(n, duration, **overrides))
    rec_sc = load_scenario(scenario_for(n, duration, **{**overrides, "output.record": True}))
    quavmj.run(load_scenario(scenario_for(n, 0.01, **overrides)))  # warm: compile or load the cache
    loop_us, rec_us, status = [], [], "ok"
    for _ in range(repeats):
        res = quavmj.run(sc)
        status = res.status
        steps = res.summary["steps"]
        loop_us.append(res.summary["wall_s"] / steps * 1e6)
        if record:
            with tempfile.TemporaryDirectory() as tmp:
                s = quavmj.run(rec_sc, out_dir=Path(tmp) / "run").summary
                rec_us.append((s["wall_s"] + s["recording_finish_s"]) / s["steps"] * 1e6)
    h = sc.physics.timestep
    out = _stats(loop_us, h, row="closed_loop", n=n, status=status, steps=steps, loop=res.summary["loop"],
                 actuation=_actuation(sc))
    if record:
        out["with_recording"] = _stats(rec_us, h, row="closed_loop+recording", n=n)
        # each recorded run against the unrecorded run just before it: drifts of the VM cancel
        pairs = np.asarray(rec_us) / np.asarray(loop_us) - 1.0
        out["recording_overhead"] = float(np.median(pairs))
        out["recording_overhead_pairs"] = pairs.tolist()
    return out


def bench_whole_run(n: int, duration: float, repeats: int = 3) -> dict:
    """``quavmj.run`` with its files written (scenario, npz, summary), without and with the
    recording: what ``--record`` adds to the wall time of a whole run."""
    from quavmj.config.scenario import load_scenario

    quavmj.run(load_scenario(scenario_for(n, 0.01)))
    walls = {False: [], True: []}
    for _ in range(repeats):
        for record in (False, True):
            sc = load_scenario(scenario_for(n, duration, **{"output.record": record}))
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                quavmj.run(sc, out_dir=Path(tmp) / "run")
                walls[record].append(time.perf_counter() - t0)
    off, on = float(np.median(walls[False])), float(np.median(walls[True]))
    return {"row": "whole_run", "n": n, "wall_s": off, "wall_s_recording": on, "recording_overhead": on / off - 1.0}


def _actuation(sc) -> str:
    return sc.actuation


@numba.njit(cache=True)
def _controller_loop(steps, h, pos, vel, euler, omega, leader_pos, leader_vel, thrust, torque, signals, kp, ks):
    n = pos.shape[0]
    quat, R, acc, sent = np.zeros((n, 4)), np.zeros((n, 3, 3)), np.zeros(3), np.zeros((n, 2))
    for k in range(steps):
        formation_step(k, k * h, pos, vel, quat, R, euler, omega, leader_pos, leader_vel, acc, thrust, torque, signals,
                       sent, kp, ks)


def bench_controller(n: int, steps: int = 2000, repeats: int = 5) -> dict:
    """Row (c): the controller alone, compiled loop and per Python call, fixed plausible inputs."""
    from quavmj.config.scenario import load_scenario
    from quavmj.physics.leader import evaluate
    from quavmj.simulation.prepared import prepare

    sc = load_scenario(scenario_for(n, 1.0))
    ctrl = prepare(sc, None, None).controller  # built and reset as a run does (protocol v2: t, obs, airframe, h)
    lp, lv = evaluate(sc.leader, np.array([0.0]))
    offsets = np.asarray(sc.agents.offsets, float)
    pos, vel, euler, omega = offsets + lp[0], np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    euler[:, 2] = 0.5
    obs = Observation(pos, vel, euler, omega, lp[0], lv[0])
    thrust, torque = np.zeros(n), np.zeros((n, 3))
    kp, ks = ctrl.kernel_args
    h = sc.physics.timestep
    _controller_loop(1, h, pos, vel, euler, omega, lp[0], lv[0], thrust, torque, ctrl.signals, kp, ks)
    compiled, python = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _controller_loop(steps, h, pos, vel, euler, omega, lp[0], lv[0], thrust, torque, ctrl.signals, kp, ks)
        compiled.append((time.perf_counter() - t0) / steps * 1e6)
        t0 = time.perf_counter()
        for k in range(steps // 4):
            ctrl.step(k, k * h, obs, thrust, torque)
        python.append((time.perf_counter() - t0) / (steps // 4) * 1e6)
    return {"compiled": _stats(compiled, h, row="controller", n=n),
            "python_call": _stats(python, h, row="controller_python_call", n=n)}


def bench_plant_compiled(n: int, duration: float = 2.0, repeats: int = 5) -> dict:
    """Row (b) as the runner drives it: the compiled chunk loop with a hover 'controller'."""
    from quavmj.bench.hover_floor import HoverFloor
    from quavmj.config.scenario import load_scenario
    from quavmj.simulation import runner

    sc = load_scenario(scenario_for(n, duration))

    def Hover():
        return HoverFloor(n, sc.physics.timestep)

    runner.run(load_scenario(scenario_for(n, 0.01)), controller=Hover())  # compile
    us = []
    for _ in range(repeats):
        res = runner.run(sc, controller=Hover())
        us.append(res.summary["wall_s"] / res.summary["steps"] * 1e6)
    return _stats(us, sc.physics.timestep, row="physics+io compiled", n=n, actuation=_actuation(sc))


def bench_startup_process(n: int = 4) -> dict:
    """Start-up in a fresh process: import, scene compile, controller build and first step
    (numba's cache warm), measured inside the child so interpreter start is not counted."""
    code = (
        "import time; t0 = time.perf_counter()\n"
        "import quavmj, quavmj.simulation.runner\n"
        "t1 = time.perf_counter()\n"
        f"from quavmj.bench.rows import scenario_for\n"
        f"r = quavmj.run(scenario_for({n}, 0.001))\n"
        "t2 = time.perf_counter()\n"
        "import json; print(json.dumps({'import_s': t1 - t0, 'build_and_first_step_s': t2 - t1, 'total_s': t2 - t0}))\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)  # warms the cache
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    return {"row": "startup", "n": n, **json.loads(out.stdout.strip().splitlines()[-1])}


def machine() -> dict:
    import mujoco

    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        cpu = platform.processor()
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "mujoco": mujoco.__version__, "platform": platform.platform()}


def _duration(n: int, quick: bool) -> float:
    base = {4: 40.0, 16: 10.0, 64: 4.0, 256: 1.0}.get(n, max(0.5, 160.0 / n))
    return base / 8 if quick else base


def run_bench(sizes=SIZES, repeats: int = 3, quick: bool = False, log: Callable[[str], None] = print) -> dict:
    """All rows for every N; returns the JSON-able report."""
    from quavmj.bench.plant_timing import bench_io, bench_physics

    report: dict[str, Any] = {"machine": machine(), "rows": []}
    log(" ".join(f"{k}={v}" for k, v in report["machine"].items()))
    report["startup"] = bench_startup_process(4)
    log(f"start-up N=4 (import {report['startup']['import_s']:.2f} s + build and first step "
        f"{report['startup']['build_and_first_step_s']:.2f} s) = {report['startup']['total_s']:.2f} s")
    log(f"{'N':>4} {'act':>9} | {'(a) mj_step':>11} {'(b) +I/O':>9} {'(b) py':>8} | {'(c) ctrl':>8} {'ctrl py':>8} |"
        f" {'(d) loop':>9} {'RT x':>6} {'(d)/(b)':>7} | {'(e) +rec':>9} {'rec %':>6} | {'(d)/N':>6}")
    for n in sizes:
        dur = _duration(n, quick)
        from quavmj.config.scenario import load_scenario

        act = _actuation(load_scenario(scenario_for(n, dur)))
        steps = int(min(20_000, dur * 1000))
        a = bench_physics(n, actuation=act, steps=steps, repeats=repeats)
        b_py = bench_io(n, actuation=act, steps=steps, repeats=repeats)
        b = bench_plant_compiled(n, duration=dur, repeats=repeats)
        c = bench_controller(n, steps=max(200, steps // 10), repeats=repeats)
        d = bench_closed_loop(n, dur, repeats=repeats, record=True)
        row = {"n": n, "actuation": act, "duration_s": dur, "a_physics": a, "b_physics_io": b, "b_physics_io_python": b_py,
               "c_controller": c["compiled"], "c_controller_python_call": c["python_call"], "d_closed_loop": d,
               "e_with_recording": d["with_recording"], "d_over_b": d["us_per_step"] / b["us_per_step"],
               "d_per_agent_us": d["us_per_step"] / n}
        report["rows"].append(row)
        log(f"{n:>4} {act:>9} | {a['us_per_step']:>11.1f} {b['us_per_step']:>9.1f} {b_py['us_per_step']:>8.1f} |"
            f" {c['compiled']['us_per_step']:>8.1f} {c['python_call']['us_per_step']:>8.1f} |"
            f" {d['us_per_step']:>9.1f} {d['real_time_factor']:>6.1f} {row['d_over_b']:>7.2f} |"
            f" {d['with_recording']['us_per_step']:>9.1f} {100 * d['recording_overhead']:>5.1f}% |"
            f" {row['d_per_agent_us']:>6.2f}")
    log("µs per physics step, median of repeats (spread in --json); RT x = real-time factor of (d).")
    report["realism"] = []
    log(f"{'N':>4} {'(f) sensors + network':>26} | {'(f) loop':>9} {'RT x':>6} {'(f)/(d)':>7}  status")
    for row in report["rows"]:
        n = row["n"]
        f = bench_closed_loop(n, _duration(n, quick), repeats=repeats, **REALISM)
        f["f_over_d"] = f["us_per_step"] / row["d_closed_loop"]["us_per_step"]
        report["realism"].append(f)
        log(f"{n:>4} {'':>26} | {f['us_per_step']:>9.1f} {f['real_time_factor']:>6.1f} {f['f_over_d']:>7.2f}  "
            f"{f['status']}")
    report["controllers"] = []
    log(f"{'N':>4} {'controller':>26} | {'(d) loop':>9} {'RT x':>6}  loop")
    for n in sizes:
        for label, kind in CONTROLLER_ROWS:
            if kind.endswith("PDFormation") and n != 4:
                continue  # a pure-Python controller: N = 4 is its row
            d = bench_closed_loop(n, _duration(n, quick), repeats=repeats, **{"controller.kind": kind})
            report["controllers"].append({"n": n, "controller": label, "kind": kind, **d})
            log(f"{n:>4} {label:>26} | {d['us_per_step']:>9.1f} {d['real_time_factor']:>6.1f}  {d['loop']}")
    report["airframes"] = []
    log(f"{'N':>4} {'airframe (SE(3) controller)':>34} | {'(d) loop':>9} {'RT x':>6}")
    for n in [n for n in sizes if n in AIRFRAME_SIZES]:
        for label, overrides in AIRFRAME_ROWS:
            d = bench_closed_loop(n, _duration(n, quick), repeats=repeats, **{"controller.kind": "se3", **overrides})
            report["airframes"].append({"n": n, "airframe": label, **overrides, **d})
            log(f"{n:>4} {label:>34} | {d['us_per_step']:>9.1f} {d['real_time_factor']:>6.1f}")
    if 4 in sizes:
        w = bench_whole_run(4, _duration(4, quick), repeats)
        report["whole_run"] = w
        log(f"whole run N=4 with its files: {w['wall_s']:.2f} s; with --record {w['wall_s_recording']:.2f} s "
            f"(+{100 * w['recording_overhead']:.1f} %)")
    if not quick:  # the environments and video (row (g)): `quavmj bench --envs` measures them alone
        from quavmj.bench.env_timing import run_env_rows

        report["envs"] = run_env_rows(log, repeats)
    return report
