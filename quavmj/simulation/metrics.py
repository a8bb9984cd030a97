"""A run's arrays and metrics from its log: the ``timeseries.npz`` members and ``summary.json``.

``series`` turns log rows into the arrays of the run-directory contract (docs/run-directory.md);
``summary`` computes the per-agent metrics: tracking error after ``settle_s``, the tightest margin
and first violation of each constraint group, transmissions, saturated steps.
"""

from __future__ import annotations

import importlib
import math
from typing import Any

import numpy as np

from quavmj import __version__
from quavmj.simulation import trigger_metrics
from quavmj.simulation.compose import build_constraints
from quavmj.simulation.stages import measure as measure_stage

__all__ = ["GROUP_STATE", "series", "first_violation", "settle_used", "measured", "summary"]

#: The state array each constraint group bounds.
GROUP_STATE = {"p1": "pos", "p2": "vel", "att1": "euler", "att2": "omega"}


def series(r, r0: int, r1: int) -> dict[str, np.ndarray]:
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
    }
    # Each controller loop's transmissions as the runner counts them: the controller's flags at its
    # control steps (between calls the flags are held in memory but nothing is sent).
    loops = tuple(getattr(r.controller, "loops", ()))
    called = (ks % r.w.control_every == 0)[:, None]
    flags = {f"trigger_{loop}": (log.transmitted[r0:r1, :, j] > 0.5) & called for j, loop in enumerate(loops)}
    layout = r.controller.signal_layout
    for name, sl in layout.items():
        if name in flags:  # the runner's flags take the name (the paper's controller logs the same)
            continue
        block = log.signals[r0:r1, :, sl]
        # a controller signal never replaces a state or command array of the run
        key = name if name not in out else f"signal_{name}"
        out[key] = block[..., 0] if block.shape[-1] == 1 else block
    out.update(flags)
    for name in ("dist_est_p", "dist_est_att"):  # a controller without observers
        out.setdefault(name, np.full_like(out["dist_true_p"], np.nan))
    for stage, state in r.plan.with_states(r.states):  # the enabled stages' own arrays
        if stage.report:
            out.update(importlib.import_module(stage.report).series(r, state, r0, r1))
    bounds = build_constraints(sc).evaluate(t, leader, sc.n)
    for group, (lo, hi) in bounds.items():
        out[f"lo_{group}"] = lo
        out[f"hi_{group}"] = hi
    return {k: np.ascontiguousarray(v) for k, v in out.items()}


def first_violation(series: dict[str, np.ndarray], group: str) -> tuple[np.ndarray, np.ndarray]:
    """Per agent: worst margin (min over time and axes) and the first time it is negative (NaN if never)."""
    x = series[GROUP_STATE[group]]
    margin = np.minimum(series[f"hi_{group}"] - x, x - series[f"lo_{group}"]).min(axis=2)  # (T, N)
    if margin.shape[0] == 0:
        n = x.shape[1]
        return np.full(n, np.nan), np.full(n, np.nan)
    bad = margin < 0
    first = np.where(bad.any(axis=0), series["t"][bad.argmax(axis=0)], np.nan)
    return margin.min(axis=0), first


def settle_used(t: np.ndarray, settle_s: float) -> float:
    """Where the tracking metrics start: ``settle_s``, or on a run that ends before it (a short run,
    a divergence) the run's second half (as the reports' windows), so that no metric goes missing."""
    if t.size == 0 or (t >= settle_s).any():
        return float(settle_s)
    return 0.5 * float(t[-1])


def measured(r):
    """The measure stage's state (quavmj.simulation.stages.measure): the metrics at full rate."""
    return next(state for stage, state in r.plan.with_states(r.states) if stage.name == "measure")


def summary(r, series, status: str, message: str, wall: float, k_end: int) -> dict[str, Any]:
    """summary.json: every metric from the measure stage (every step, whatever ``log_every``)."""
    sc = r.sc
    n, h = sc.n, sc.physics.timestep
    m = measured(r)
    t = np.arange(k_end) * h
    err = m.track_err[:k_end]  # (k_end, N)
    settle = settle_used(t, sc.output.settle_s)
    late = t >= settle
    loops = tuple(getattr(r.controller, "loops", ()))
    counts = {loop: r.w.sent[:, j] for j, loop in enumerate(loops)}  # counted by the runner
    first = np.where(m.first_bad >= 0, m.first_bad * h, np.nan)  # (N, 4) s
    margins = {g: (m.min_margin[:, gi] if k_end else np.full(n, np.nan), first[:, gi])
               for gi, g in enumerate(measure_stage.GROUPS)}
    agents = []
    for i in range(n):
        e = err[late, i]
        agent = {
            "agent": i,
            "quav": i + 1,
            "rms_track_err": float(np.sqrt(np.mean(e**2))) if e.size else None,
            "max_track_err": float(e.max()) if e.size else None,
            "min_margin": {g: _num(margins[g][0][i]) for g in GROUP_STATE},
            "first_violation_s": {g: _num(margins[g][1][i]) for g in GROUP_STATE},
            "triggers_p": int(counts["p"][i]) if "p" in counts else None,
            "triggers_att": int(counts["att"][i]) if "att" in counts else None,
            **{f"triggers_{loop}": int(c[i]) for loop, c in counts.items() if loop not in ("p", "att")},
            "saturated_steps": int(r.sat_count[i]),
            "steps": int(k_end),
        }
        agents.append(agent)
    for agent, more in zip(agents, trigger_metrics.events(r, m.transmit, k_end)):
        agent.update(more)
    extra: dict[str, Any] = {}
    for stage, state in r.plan.with_states(r.states):
        if stage.report:
            run_level, per_agent = importlib.import_module(stage.report).summary(r, state, k_end)
            extra.update(run_level)
            for agent, more in zip(agents, per_agent):
                _merge(agent, more)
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
        "settle_s_used": settle,  # < settle_s when the run ended before it (see settle_used)
        "constraints_held": not violated,
        "saturated": bool(r.sat_count.any()),
        "seed": sc.seed,
        "loop": "compiled" if r.compiled else "python",
        "actuation": "wrench" if r.scene.wrench_mode else "actuators",
        "quavmj_version": __version__,
        **extra,
        "agents": agents,
    }


def _merge(into: dict, more: dict) -> None:
    """``into.update(more)``, merging tables that both have (a stage's per-loop ``events``)."""
    for key, value in more.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value


def _num(x: float) -> float | None:
    return None if (x is None or not np.isfinite(x)) else float(x)
