"""``quavmj bench`` rows of issue 19: the environment's steps per second and the video's frames per second.

* ``FormationEnv.step`` at a 10 ms control period (ten 1 ms physics steps per ``step``), N agents, a held
  hover action on the hover scenario without disturbances (a policy that never ends the episode: the
  row times the environment, not resets), in this process; ``FormationVectorEnv`` with 2 and 8 such
  environments over 2 processes (this one and a worker), this machine's ceiling for the same split
  (both processes stepping with no hand-off, each vector step counted as long as the slower half), and
  ``gymnasium.vector.AsyncVectorEnv`` with 2 in two worker processes, each against one environment.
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


def _make(n: int):
    from quavmj.envs import FormationEnv

    return FormationEnv(**env_kwargs(n))


def _chunks(envs: list, action: np.ndarray, k: int) -> np.ndarray:
    """Step every environment once, ``k`` times over; each round's duration (s)."""
    d = np.empty(k)
    t = time.perf_counter()
    for j in range(k):
        for env in envs:
            env.step(action)
        now = time.perf_counter()
        d[j], t = now - t, now
    return d


def bench_env(n: int = 4, steps: int = 2000, repeats: int = 3) -> dict:
    """Env steps per second of ``FormationEnv.step`` (median of ``repeats``; min and max in the row)."""
    env = _make(n)
    env.reset(seed=0)
    a = _hover(env)
    _chunks([env], a, 20)  # warm (the span compiles or loads from the cache at the first reset)
    rates = []
    for _ in range(repeats):
        env.reset(seed=0)
        rates.append(steps / float(_chunks([env], a, steps).sum()))
    period = env.episode.config.control_period
    med = float(np.median(rates))
    return {"row": "env_step", "n": n, "control_period_s": period, "steps_per_s": med, "min": float(min(rates)),
            "max": float(max(rates)), "real_time_factor": med * period, "repeats": repeats}


def _rate(vec, copies: int, steps: int, action: np.ndarray) -> float:
    a = np.broadcast_to(action, (copies, *action.shape)).copy()
    t0 = time.perf_counter()
    for _ in range(steps):
        vec.step(a)
    return copies * steps / (time.perf_counter() - t0)


def _free_run(conn, n: int, m: int) -> None:
    """The ceiling's other process: ``m`` environments; each message ``k`` steps them :func:`_chunks`
    ``k`` and answers the durations; ``0`` ends it."""
    from quavmj.processes.lifetime import end_with_parent

    end_with_parent()
    envs = [_make(n) for _ in range(m)]
    for env in envs:
        env.reset(seed=0)
    action = _hover(envs[0])
    _chunks(envs, action, 20)
    conn.send("ready")
    while k := conn.recv():
        conn.send(_chunks(envs, action, k))


class _Ceiling:
    """This machine's ceiling for ``copies`` environments split as ``FormationVectorEnv`` splits them
    over this process and one other: both step their share round after round with no hand-off at all,
    and a round ends when the slower of the two ends it (the rate a vector environment with a free
    hand-off would get). Between two processes stepping independently, the slower one's rounds would
    not hold the faster one back: on a VM whose vCPUs run at different speeds from moment to moment,
    that sum is higher than any synchronised pair can reach."""

    def __init__(self, n: int, copies: int) -> None:
        import multiprocessing

        self.local, self.other = -(-copies // 2), copies // 2
        self.envs = [_make(n) for _ in range(self.local)]
        for env in self.envs:
            env.reset(seed=0)
        self.action = _hover(self.envs[0])
        ctx = multiprocessing.get_context("spawn")
        self.conn, there = ctx.Pipe()
        self.proc = ctx.Process(target=_free_run, args=(there, n, self.other), daemon=True)
        self.proc.start()
        there.close()
        if self.conn.recv() != "ready":
            raise RuntimeError("the ceiling's process did not start")

    def rate(self, rounds: int) -> float:
        """Steps per second, summed over the copies, of ``rounds`` rounds, each as long as its slower half."""
        self.conn.send(rounds)
        here = _chunks(self.envs, self.action, rounds)
        there = self.conn.recv()
        return (self.local + self.other) * rounds / float(np.maximum(here, there).sum())

    def close(self) -> None:
        self.conn.send(0)
        self.proc.join(5.0)
        if self.proc.is_alive():
            self.proc.kill()


def bench_vector_env(n: int = 4, copies: tuple[int, ...] = (2, 8), rounds: int = 5, steps: int = 2000) -> dict:
    """Steps per second, summed over the copies, of :class:`~quavmj.envs.FormationVectorEnv` with
    ``copies`` environments over 2 processes (this one included), of this machine's ceiling for the
    same split (:class:`_Ceiling`), and of ``gymnasium.vector.AsyncVectorEnv`` with 2 environments in
    as many worker processes.

    This VM's speed drifts within seconds, so every row is measured in each of ``rounds`` rounds
    (``steps`` environment steps per row and round), between two measurements of one environment in
    this process; a row's speed-up is the median over the rounds of its rate over the mean of the two
    single-environment rates around it, and its efficiency the median of its rate over the ceiling's
    in the same round.
    """
    import functools

    import gymnasium

    from quavmj.envs import FormationVectorEnv

    env = _make(n)
    env.reset(seed=0)
    action = _hover(env)
    _chunks([env], action, 20)
    kinds: dict = {}
    try:
        for m in copies:
            kinds[("FormationVectorEnv", m)] = FormationVectorEnv(m, 2, **env_kwargs(n))
            kinds[("ceiling", m)] = _Ceiling(n, m)
        kinds[("AsyncVectorEnv", 2)] = gymnasium.vector.AsyncVectorEnv([functools.partial(_make, n)] * 2,
                                                                        context="spawn")
        for (kind, m), vec in kinds.items():
            if kind != "ceiling":
                vec.reset(seed=0)
                _rate(vec, m, 20, action)
        rates: dict = {key: [] for key in kinds}
        ones = []
        def one() -> float:
            return 1.0 / float(np.mean(_chunks([env], action, steps // 2)))

        for _ in range(rounds):
            before = one()
            for (kind, m), vec in kinds.items():
                k = max(1, steps // m)
                rates[kind, m].append(vec.rate(k) if kind == "ceiling" else _rate(vec, m, k, action))
            ones.append(0.5 * (before + one()))
    finally:
        for vec in kinds.values():
            vec.close()
    one = np.array(ones)
    rows = []
    for (kind, m), r in rates.items():
        r = np.array(r)
        row = {"kind": kind, "copies": m, "steps_per_s": float(np.median(r)), "speedup": float(np.median(r / one)),
               "speedup_min": float((r / one).min()), "speedup_max": float((r / one).max())}
        if kind == "FormationVectorEnv":
            row["efficiency"] = float(np.median(r / np.array(rates["ceiling", m])))
        rows.append(row)
    return {"row": "vector_env", "n": n, "workers": 2, "rounds": rounds, "one_env_steps_per_s": float(np.median(one)),
            "rows": rows}


_RENDER = """
import json, time, numpy as np
from quavmj.config.scenario import load_scenario
from quavmj.outputs.video.render import FrameRenderer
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
    """Frames per second of :class:`~quavmj.outputs.video.render.FrameRenderer` with ``MUJOCO_GL=backend``."""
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
        log(f"over 2 processes, against one env in one process ({v['one_env_steps_per_s']:.0f} steps/s), "
            f"median of {v['rounds']} rounds (min-max):")
        for r in v["rows"]:
            label = "ceiling (no hand-off)" if r["kind"] == "ceiling" else r["kind"]
            extra = f", {100 * r['efficiency']:.0f} % of the ceiling" if "efficiency" in r else ""
            log(f"  {label}, {r['copies']} copies: {r['steps_per_s']:.0f} steps/s = {r['speedup']:.2f}x "
                f"({r['speedup_min']:.2f}-{r['speedup_max']:.2f}){extra}")
    out["render"] = []
    for backend in ("egl", "osmesa"):
        r = bench_render(backend)
        out["render"].append(r)
        log(f"render 640x480 {backend}: " + (f"{r['fps']:.1f} frames/s" if r["fps"] else f"unavailable ({r['error']})"))
    return out
