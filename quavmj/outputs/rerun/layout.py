"""Which plot entities a recording holds, from which arrays, and the colours they are drawn in.

One entity per view (:class:`Plot`): rerun's legend lists every series of the entities a view
shows, hidden ones included, so a view onto a subset of a wide entity lists the wrong series.
A plot's series either are columns of the run's arrays or are derived from them on the logged
rows (:func:`derive`): the tracking error in mm, each constrained state relative to its bounds,
the observers' estimation error, the tightest barrier margin relative to its bound. Those are
what a reader of the paper judges, and each is on one unit per axis. The blueprint
(``blueprint``) arranges the plots; the writer (``plots``) only moves data.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["Col", "Plot", "layout", "derive", "known", "per_agent", "n_components", "agent_color", "dark",
           "AGENT", "AXES", "AXIS_COLORS", "AXIS_DARK", "DARK_GREY", "LEADER_COLOR", "PALETTE"]

AXES = ("x", "y", "z")
AXIS_COLORS = [(214, 39, 40, 255), (44, 160, 44, 255), (31, 119, 180, 255)]
AXIS_DARK = [(110, 20, 20, 255), (20, 80, 20, 255), (15, 60, 90, 255)]
AXIS_FAINT = [(240, 150, 150, 255), (150, 215, 150, 255), (150, 190, 235, 255)]
DARK_GREY = (100, 100, 100, 255)
AGENT_COLORS = np.array(
    [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
     [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]],
    dtype=np.uint8,
)
#: Distinct colours for up to 10 series of one view (tab10).
PALETTE = [tuple(int(x) for x in c) + (255,) for c in AGENT_COLORS]
LEADER_COLOR = (0, 0, 0, 255)
AGENT = "agent"  # colour placeholder: the agent's own colour

#: Constraint groups: the state they bound, its component names and its unit.
GROUPS = {"p1": ("pos", AXES, "m"), "p2": ("vel", AXES, "m/s"), "att1": ("euler", ("roll", "pitch", "yaw"), "rad"),
          "att2": ("omega", ("p", "q", "r"), "rad/s")}
GROUP_TITLE = {"p1": "position", "p2": "velocity", "att1": "attitude", "att2": "body rates"}


def agent_color(i: int) -> tuple[int, int, int, int]:
    """Agent ``i``'s colour, the same in every view (the palette repeats beyond its length)."""
    return PALETTE[i % len(PALETTE)]


def dark(c: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """The same hue, darker: a second series of one agent that must not look like the first."""
    return int(c[0] * 0.45), int(c[1] * 0.45), int(c[2] * 0.45), 255


_KNOWN = {
    "t", "pos", "quat", "vel", "euler", "omega", "leader", "ref_pos", "thrust", "torque",
    "dist_true_p", "dist_est_p", "dist_true_att", "dist_est_att", "trigger_p", "trigger_att",
    "dist_force", "trig_err_p", "trig_err_att", "eps_p", "eps_att",
    "thr_p", "thr_att", "trig_thr_p", "trig_thr_att",  # either name of the threshold
    "count_p", "count_att",  # logged from trigger_p / trigger_att instead
    "tree_ok",  # the network's spanning tree: network
}


class Col(NamedTuple):
    """One series of a plot: ``arrays[key][:, i, comp]`` (``comp`` None: a (T, N) array)."""

    key: str
    comp: int | None
    name: str
    color: object
    width: float


class Plot(NamedTuple):
    """A plot entity ``plots/quad_i/<path>`` and its views: ``(title, settled)`` pairs, where a
    settled view shows only t >= the run's settle time (start-up transients set no y-range)."""

    path: str
    cols: tuple[Col, ...]
    views: tuple[tuple[str, bool], ...]
    y_range: tuple[float, float] | None = None
    legend: bool = True  #: False: the title says what the series are (a long legend hid the plot)


def known(key: str) -> bool:
    """Whether a logged array is one the recording has a view for (its own name or a known prefix)."""
    return key in _KNOWN or key.startswith(("lo_", "hi_", "margin_", "link_", "delivered_", "dropped_"))


def per_agent(key: str, v: NDArray, N: int) -> bool:
    """(T, N) and (T, N, ...) arrays carry the agent axis; ``leader`` (T, 3) and the network's
    per-link arrays (T, E) never do (E may equal N)."""
    return key != "leader" and not key.startswith("link_") and v.ndim >= 2 and v.shape[1] == N


def n_components(v: NDArray) -> int:
    """Components per row of a logged ``(rows, N, ...)`` array: 1 for ``(rows, N)``, else the product of the rest."""
    return 1 if v.ndim == 2 else int(np.prod(v.shape[2:]))


def derive(a: Mapping[str, NDArray]) -> dict[str, NDArray]:
    """The derived per-agent arrays of some rows of ``a`` (the logged rows only: cheap)."""
    out: dict[str, NDArray] = {}
    if "pos" in a and "ref_pos" in a:
        out["_track_err_mm"] = 1e3 * (a["pos"] - a["ref_pos"])
    for g, (state, _, _) in GROUPS.items():
        lo, hi = a.get(f"lo_{g}"), a.get(f"hi_{g}")
        if state in a and lo is not None and hi is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                out[f"_rel_{g}"] = (2.0 * a[state] - hi - lo) / (hi - lo)
        m = a.get(f"margin_{g}")
        if m is not None:
            k = 0.5 * (hi - lo) if lo is not None and hi is not None and hi.shape == m.shape else 1.0
            with np.errstate(divide="ignore", invalid="ignore"):
                rel = m / k
            out[f"_margin_{g}"] = rel if rel.ndim == 2 else rel.min(axis=tuple(range(2, rel.ndim)))
    for loop in ("p", "att"):
        est, true = a.get(f"dist_est_{loop}"), a.get(f"dist_true_{loop}")
        if est is not None and true is not None:
            out[f"_est_err_{loop}"] = est - true
        err = a.get(f"trig_err_{loop}")
        thr = next((a[k] for k in (f"trig_thr_{loop}", f"thr_{loop}") if k in a), None)
        if err is not None and thr is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                out[f"_trig_ratio_{loop}"] = err / thr
    return out


def layout(s: Mapping[str, NDArray], continuous: list[str]) -> list[Plot]:
    """The decimated plot entities of one agent, from which arrays the run logged (``s``, with
    :func:`derive`'s arrays added). ``continuous`` are the generic (controller) arrays that are
    not held signals: one plot each."""
    out: list[Plot] = []

    def plot(path, cols, views, y_range=None, legend=True):
        cols = tuple(c for c in cols if c.key in s)
        if cols:
            out.append(Plot(path, cols, tuple(views), y_range, legend))

    plot("tracking/error", [Col("_track_err_mm", k, f"e_{x} (mm)", AXIS_COLORS[k], 2.0) for k, x in enumerate(AXES)],
         [("tracking error p - p_ref (mm), whole run", False), ("tracking error p - p_ref (mm), settled", True)])
    # Paper Figs 5-11, normalised: +-1 is the bound, whatever the unit and however the bound varies.
    for g, (_, comps, unit) in GROUPS.items():
        plot(f"constraints/{GROUP_TITLE[g].replace(' ', '_')}",
             [Col(f"_rel_{g}", k, f"{x} / bound", AXIS_COLORS[k], 2.0) for k, x in enumerate(comps)],
             [(f"{GROUP_TITLE[g]} ({unit}) / bounds: +-1 on them", False)], (-1.1, 1.1))
    # Figs 12-17: the estimate over the true value (a wide faint band under a thin dark line), and
    # the estimation error on an axis of its own.
    for loop, D, unit, title in (("p", "D1", "m/s^2", "position"), ("att", "D2", "rad/s^2", "attitude")):
        cols = [Col(f"dist_true_{loop}", k, f"{D}_{x} true ({unit})", AXIS_FAINT[k], 4.0) for k, x in enumerate(AXES)]
        cols += [Col(f"dist_est_{loop}", k, f"{D}_{x} estimate ({unit})", AXIS_DARK[k], 1.5) for k, x in enumerate(AXES)]
        # six series: their legend hid the top right quarter of the plot; the title says them instead,
        # short enough for the viewer not to cut it (it showed "...(dark); x y" of a longer one)
        plot(f"observers/{D}", cols, [(f"{D}: true wide, estimate thin; x y z = R G B", False)],
             legend=False)
        plot(f"observers/{D}_error", [Col(f"_est_err_{loop}", k, f"{D}_{x} est - true ({unit})", AXIS_COLORS[k], 2.0)
                                      for k, x in enumerate(AXES)],
             [(f"{D} estimation error ({title} loop), settled", True)])
    # The trigger error over its adaptive threshold: the loop transmits at 1. (Error and threshold
    # on one axis put a 0.035 threshold under peaks of 8 to 400: invisible.)
    for loop, title in (("p", "position"), ("att", "attitude")):
        # (The viewer cut a longer title at the width of a 2-column grid: what transmits is in the legend.)
        plot(f"triggers/{title}", [Col(f"_trig_ratio_{loop}", None, "error / threshold (transmits at 1)", AGENT, 1.5)],
             [(f"{title} trigger: error / threshold, settled", True)], (0.0, 1.5))
    plot("barrier/eps", [Col("eps_p", None, "eps_p", AGENT, 4.0), Col("eps_att", None, "eps_att", LEADER_COLOR, 1.5)],
         [("eps(t) of both loops", False)])
    plot("barrier/margins", [Col(f"_margin_{g}", None, f"{g} ({GROUP_TITLE[g]})", PALETTE[j], 2.0)
                             for j, g in enumerate(GROUPS)],
         [("tightest barrier margin / its bound (0 = on the bound)", False)], (-0.05, 1.05))
    for key in continuous:
        n = n_components(s[key])
        plot(f"controller/{key}", [Col(key, None if n == 1 else m, key if n == 1 else f"{key}[{m}]",
                                       AXIS_COLORS[m] if n == 3 else PALETTE[m % len(PALETTE)], 1.5) for m in range(n)],
             [(f"{key}, settled", True)])  # a start-up spike (u_att: 1130 at 0.23 s, 31 after) set the range
    return out
