"""Event-trigger metrics of any controller, per agent and loop (summary.json ``events``).

From the transmissions the runner counted (``w.sent``) and the measure stage's flags of every
step (``transmit_<loop>``: a loop transmits at a control step where its flag is up):

* ``transmissions``, ``control_calls`` and ``rate_vs_time_driven`` = transmissions / calls (a
  time-driven loop sends at every call: 1.0);
* inter-event times [s] between successive transmissions: ``iet_mean_s``, ``iet_median_s``,
  ``iet_min_s``, ``iet_p5_s`` (5th percentile, numpy's linear interpolation), exact whatever
  ``log_every``; ``iet_at_period_fraction``, the fraction of them equal to one control period, the
  shortest a trigger can give (a loop that fires on consecutive calls is Zeno-like at that resolution);
* what reached the actuator: with the ideal onboard link every transmission is ``delivered`` at
  once (``dropped`` 0, latency 0) and ``longest_gap_s`` is the longest time without a
  transmission (from t = 0 and to the end included); with ``network.command_link = "radio"`` the
  command-link stage replaces these with what its links delivered
  (``quavmj.simulation.stages.command.summary``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["events"]


def _loop_events(flags: np.ndarray, sent: int, calls: int, h: float, k_end: int, every: int = 1) -> dict:
    out = {"transmissions": sent, "control_calls": calls, "rate_vs_time_driven": sent / calls if calls else None,
           "iet_mean_s": None, "iet_median_s": None, "iet_min_s": None, "iet_p5_s": None,
           "iet_at_period_fraction": None, "delivered": sent, "dropped": 0,
           "latency_mean_s": 0.0 if sent else None, "latency_max_s": 0.0 if sent else None, "longest_gap_s": None}
    ks = np.flatnonzero(flags)
    if ks.size >= 2:
        steps = np.diff(ks)
        iet = steps * h
        out.update(iet_mean_s=float(iet.mean()), iet_median_s=float(np.median(iet)), iet_min_s=float(iet.min()),
                   iet_p5_s=float(np.percentile(iet, 5)), iet_at_period_fraction=float(np.mean(steps <= every)))
    edges = np.concatenate([[0], ks, [k_end]])
    out["longest_gap_s"] = float(np.diff(edges).max() * h)
    return out


def events(r, transmit: np.ndarray, k_end: int) -> list[dict]:
    """Per agent ``{"events": {loop: {...}}}`` (the module docstring); ``transmit`` ``(steps, N,
    loops)`` the flags of every step."""
    sc = r.sc
    h, every = sc.physics.timestep, r.w.control_every
    loops = tuple(getattr(r.controller, "loops", ()))
    calls = -(-k_end // every)
    out = []
    for i in range(sc.n):
        ev = {}
        for j, loop in enumerate(loops):
            ev[loop] = _loop_events(transmit[:k_end, i, j], int(r.w.sent[i, j]), calls, h, k_end, every)
        out.append({"events": ev})
    return out
