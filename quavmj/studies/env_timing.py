"""``quavmj bench`` rows of issue 19: the environment's steps per second and the video's frames per second.

* ``FormationEnv.step`` at a 10 ms control period (ten 1 ms physics steps per ``step``), N agents, a held
  hover action on the hover scenario without disturbances (a policy that never ends the episode: the
  row times the environment, not resets), in this process; ``FormationVectorEnv`` with 2 and 8 such
  environments over 2 processes (this one and a worker), and ``gymnasium.vector.AsyncVectorEnv`` with
  2 in two worker processes, each against one environment.
* 640x480 frames of the paper formation, in a fresh process per GL backend (``MUJOCO_GL`` is fixed at
  import): EGL and OSMesa where they load.

A benchmark, never a timed test. Needs the ``rl`` extra (the env rows) and MuJoCo's GL (the render rows).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

__all__ = ["env_kwargs", "bench_env", "bench_vector_env", "bench_render", "run_env_rows"]


def env_kwargs(n: int, duration: float = 1000.0) -> dict:
    """The benchmark's environment: the hover scenario for N agents on a 2 m grid, no disturbance."""
    side = int(np.ceil(np.sqrt(n)))
    i = np.arange(n)
    offsets = np.stack([2.0 * (i % side), 2.0 * (i // side), np.zeros(n)], axis=1).tolist()
    overrides = {"duration": duration, "disturbance": [], "agents.n": n, "agents.offsets": offsets,
                 "agents.init_pos": offsets, "graph.kind": "tree"}
    return {"scenario": "hover", "overrides": overrides, "control_period": 0.01, "terminate_on_violation": False}


def _hover(env) -> np.ndarray:
    ep = env.unwrapped.episode
    cmd = np.zeros((ep.n, 4))
    cmd[:, 0] = ep.run.w.mass * ep.sc.physics.gravity
    return ep.actions.normalise(cmd)


def bench_env(n: int = 4, steps: int = 2000, repeats: int = 3) -> dict:
    """Env steps per second of ``FormationEnv.step`` (median of ``repeats``; min and max in the row)."""
    from quavmj.envs import FormationEnv

    env = FormationEnv(**env_kwargs(n))
    env.reset(seed=0)
    a = _hover(env)
    for _ in range(20):  # warm (the span compiles or loads from the cache at the first reset)
        env.step(a)
    rates = []
    for _ in range(repeats):
        env.reset(seed=0)
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(a)
        rates.append(steps / (time.perf_counter() - t0))
    period = env.episode.config.control_period
    med = float(np.median(rates))
    return {"row": "env_step", "n": n, "control_period_s": period, "steps_per_s": med, "min": float(min(rates)),
            "max": float(max(rates)), "real_time_factor": med * period, "repeats": repeats}


def _make(n: int):
    from quavmj.envs import FormationEnv

    return FormationEnv(**env_kwargs(n))


def _rate(vec, copies: int, steps: int, action: np.ndarray) -> float:
    vec.reset(seed=0)
    a = np.broadcast_to(action, (copies, *action.shape)).copy()
    for _ in range(20):
        vec.step(a)
    t0 = time.perf_counter()
    for _ in range(steps):
        vec.step(a)
    return copies * steps / (time.perf_counter() - t0)


def bench_vector_env(n: int = 4, workers: int = 2, copies: tuple[int, ...] = (2, 8), steps: int = 4000) -> dict:
    """Steps per second, summed over the copies, of :class:`~quavmj.envs.FormationVectorEnv` with
    ``copies`` environments over ``workers`` processes (this one included), and of
    ``gymnasium.vector.AsyncVectorEnv`` with ``workers`` environments in as many worker processes;
    each against one environment in this process (``steps`` environment steps per row)."""
    import functools

    import gymnasium

    from quavmj.envs import FormationVectorEnv

    one = bench_env(n, 2000, repeats=1)["steps_per_s"]
    action = _hover(_make(n))
    rows = []
    for m in copies:
        vec = FormationVectorEnv(m, workers, **env_kwargs(n))
        try:
            rate = _rate(vec, m, max(1, steps // m), action)
        finally:
            vec.close()
        rows.append({"kind": "FormationVectorEnv", "copies": m, "steps_per_s": rate, "speedup": rate / one})
    vec = gymnasium.vector.AsyncVectorEnv([functools.partial(_make, n)] * workers, context="spawn")
    try:
        rate = _rate(vec, workers, max(1, steps // workers), action)
    finally:
        vec.close()
    rows.append({"kind": "AsyncVectorEnv", "copies": workers, "steps_per_s": rate, "speedup": rate / one})
    return {"row": "vector_env", "n": n, "workers": workers, "one_env_steps_per_s": one, "rows": rows}


_RENDER = """
import json, time, numpy as np
from quavmj.config.scenario import load_scenario
from quavmj.outputs.video import FrameRenderer
sc = load_scenario("paper")
fr = FrameRenderer(sc, {w}, {h})
pos = np.asarray(sc.agents.offsets, float); q = np.tile([1.0, 0, 0, 0], (sc.n, 1)); lead = np.zeros(3)
for _ in range(5):
    fr.frame(pos, q, lead, pos)
t0 = time.perf_counter()
for i in range({frames}):
    fr.frame(pos + 0.001 * i, q, lead, pos)
print(json.dumps({{"fps": {frames} / (time.perf_counter() - t0)}}))
"""


def bench_render(backend: str, width: int = 640, height: int = 480, frames: int = 60) -> dict:
    """Frames per second of :class:`~quavmj.outputs.video.FrameRenderer` with ``MUJOCO_GL=backend``."""
    env = {**os.environ, "MUJOCO_GL": backend}
    env.pop("PYOPENGL_PLATFORM", None)
    proc = subprocess.run([sys.executable, "-c", _RENDER.format(w=width, h=height, frames=frames)], env=env,
                          capture_output=True, text=True, timeout=600)
    row = {"row": "render", "backend": backend, "width": width, "height": height}
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines()
        return {**row, "fps": None, "error": lines[-1] if lines else f"exit {proc.returncode}"}
    return {**row, **json.loads(proc.stdout.strip().splitlines()[-1])}


def run_env_rows(log=print, repeats: int = 3) -> dict:
    """Every row of this module, logged as they are measured."""
    out: dict = {}
    try:
        import gymnasium  # noqa: F401
        import pettingzoo  # noqa: F401
    except ImportError:
        log("environment rows: skipped (pip install 'quavmj[rl]')")
    else:
        e = bench_env(4, repeats=repeats)
        out["env_step"] = e
        log(f"FormationEnv.step N=4, 10 ms period: {e['steps_per_s']:.0f} steps/s ({e['min']:.0f}-{e['max']:.0f}), "
            f"{e['real_time_factor']:.1f}x real time")
        v = bench_vector_env(4)
        out["vector_env"] = v
        for r in v["rows"]:
            log(f"{r['kind']}, {r['copies']} copies over 2 processes: {r['steps_per_s']:.0f} steps/s = "
                f"{r['speedup']:.2f}x one env ({v['one_env_steps_per_s']:.0f})")
    out["render"] = []
    for backend in ("egl", "osmesa"):
        r = bench_render(backend)
        out["render"].append(r)
        log(f"render 640x480 {backend}: " + (f"{r['fps']:.1f} frames/s" if r["fps"] else f"unavailable ({r['error']})"))
    return out
