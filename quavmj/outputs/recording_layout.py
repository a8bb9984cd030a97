"""Which entities a recording holds and how its saved blueprint arranges them.

The layout is derived from the arrays a run logged: a plot entity per figure family and agent
(:class:`Wide`), one view per component or signal onto it. Kept apart from the writer
(``recording.py``) so that the writer only moves data.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

__all__ = ["Col", "Wide", "layout", "blueprint", "known", "per_agent", "n_components", "agent_color", "AGENT", "AXES",
           "AXIS_COLORS", "AXIS_DARK", "DARK_GREY", "LEADER_COLOR"]

AXES = ("x", "y", "z")
GREY = (150, 150, 150, 255)
AXIS_COLORS = [(214, 39, 40, 255), (44, 160, 44, 255), (31, 119, 180, 255)]
AXIS_DARK = [(110, 20, 20, 255), (20, 80, 20, 255), (15, 60, 90, 255)]
DARK_GREY = (100, 100, 100, 255)
AGENT_COLORS = np.array(
    [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
     [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]],
    dtype=np.uint8,
)
LEADER_COLOR = (0, 0, 0, 255)


def agent_color(i: int) -> tuple[int, int, int, int]:
    r, g, b = AGENT_COLORS[i % len(AGENT_COLORS)]
    return int(r), int(g), int(b), 255



_KNOWN = {
    "t", "pos", "quat", "vel", "euler", "omega", "leader", "ref_pos", "thrust", "torque",
    "dist_true_p", "dist_est_p", "dist_true_att", "dist_est_att", "trigger_p", "trigger_att",
    "dist_force", "trig_err_p", "trig_err_att", "eps_p", "eps_att",
    "thr_p", "thr_att", "trig_thr_p", "trig_thr_att",  # either name of the threshold
    "count_p", "count_att",  # logged from trigger_p / trigger_att instead
}

AGENT = "agent"  # colour placeholder: the agent's own colour


class Col(NamedTuple):
    """One series of a wide plot entity: ``series[key][:, i, comp]``, shown by view ``view``."""

    key: str
    comp: int | None
    name: str
    color: object
    width: float
    view: str


class Wide(NamedTuple):
    """A plot entity (below ``plots/quad_i``) holding several series, and the views onto it.

    One entity per figure family rather than per series: every entity row costs ~36 B of row id
    and time columns before its first value, so this halves the file. The blueprint shows each
    view's subset with a ``visible_series`` override; hidden series stay clickable in the legend.
    """

    path: str
    cols: tuple[Col, ...]
    views: tuple[tuple[str, str], ...]  # (tag, title)


def known(key: str) -> bool:
    return key in _KNOWN or key.startswith(("lo_", "hi_", "margin_"))


def per_agent(key: str, v: NDArray, N: int) -> bool:
    """(T, N) and (T, N, ...) arrays carry the agent axis; ``leader`` (T, 3) never does."""
    return key != "leader" and v.ndim >= 2 and v.shape[1] == N


def n_components(v: NDArray) -> int:
    return 1 if v.ndim == 2 else int(np.prod(v.shape[2:]))


def layout(s: Mapping[str, NDArray], continuous: list[str]) -> list[Wide]:
    """The decimated plot entities of one agent, derived from which arrays the run logged.

    ``continuous`` are the generic (controller) arrays that are not held signals. (Bounds that
    never change cost almost nothing in the file: rerun compresses its chunks.)
    """
    out: list[Wide] = []

    def wide(path, cols, views):
        cols = tuple(c for c in cols if c.key in s)
        views = tuple(v for v in views if any(c.view == v[0] for c in cols))
        if cols:
            out.append(Wide(path, cols, views))

    # Paper Figs 5-11: each state against its bounds, one view per component.
    for grp, key, comps, unit, bnd in (
        ("position", "pos", AXES, "m", "p1"),
        ("velocity", "vel", AXES, "m/s", "p2"),
        ("attitude", "euler", ("roll", "pitch", "yaw"), "rad", "att1"),
        ("rates", "omega", ("p", "q", "r"), "rad/s", "att2"),
    ):
        cols = []
        for k, x in enumerate(comps):
            cols += [Col(key, k, f"{x} ({unit})", AGENT, 2.0, x),
                     Col("ref_pos" if key == "pos" else "", k, f"{x} ref", DARK_GREY, 1.0, x),
                     Col(f"lo_{bnd}", k, f"{x} lo", GREY, 1.0, x),
                     Col(f"hi_{bnd}", k, f"{x} hi", GREY, 1.0, x)]
        views = [(x, f"{x} vs bounds") for x in comps]
        if key == "pos":
            cols += [Col("_track_err", k, f"e_{x} = p_{x} - p_ref_{x} (m)", AXIS_COLORS[k], 2.0,
                          "error") for k, x in enumerate(AXES)]
            views.insert(0, ("error", "tracking error p - p_ref"))
        wide(grp, cols, views)
    # Figs 12-17: true vs estimated lumped disturbance, per loop.
    cols = []
    for loop, D, unit in (("p", "D1", "m/s^2"), ("att", "D2", "rad/s^2")):
        for kind, shade, wd in (("true", AXIS_DARK, 1.0), ("est", AXIS_COLORS, 2.0)):
            cols += [Col(f"dist_{kind}_{loop}", k, f"{D}_{x} {kind} ({unit})", shade[k], wd, loop)
                     for k, x in enumerate(AXES)]
    wide("disturbance", cols, [("p", "D1 true vs estimated (position loop)"),
                               ("att", "D2 true vs estimated (attitude loop)")])
    # The adaptive threshold and the trigger error, per loop.
    cols = []
    for loop in ("p", "att"):
        thr = next((k for k in (f"trig_thr_{loop}", f"thr_{loop}") if k in s), f"thr_{loop}")
        cols += [Col(f"trig_err_{loop}", None, f"trigger error {loop}", AGENT, 2.0, loop),
                 Col(thr, None, f"threshold {loop}", DARK_GREY, 1.5, loop)]
    wide("triggers", cols, [("p", "position trigger error vs threshold"),
                            ("att", "attitude trigger error vs threshold")])
    # eps(t) and the barrier margins.
    cols = [Col("eps_p", None, "eps_p", AGENT, 2.0, "eps"),
            Col("eps_att", None, "eps_att", DARK_GREY, 2.0, "eps")]
    for j, key in enumerate(sorted(k for k in s if k.startswith("margin_"))):
        n = n_components(s[key])
        cols += [Col(key, None if n == 1 else m, key if n == 1 else f"{key}[{m}]",
                      agent_color(3 * j + m), 1.5, "margin") for m in range(n)]
    wide("barrier", cols, [("eps", "eps(t)"), ("margin", "barrier margins (distance to bound)")])
    # Any other controller signal, one view each.
    cols = []
    for key in continuous:
        n = n_components(s[key])
        cols += [Col(key, None if n == 1 else m, key if n == 1 else f"{key}[{m}]",
                      AXIS_COLORS[m] if n == 3 else agent_color(m), 1.5, key) for m in range(n)]
    wide("controller", cols, [(k, k) for k in continuous])
    return out



def blueprint(N: int, points: NDArray, airframe_extent: float, entities: list[Wide],
              held: list[str]) -> rrb.Blueprint:
    """3D view large on the left; per-agent tabs of tracking/constraints/observers/triggers.

    ``points`` (K, 3) are where the formation will be (any sample of its positions): the camera
    frames them, and at least ``4 * airframe_extent`` around them.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.isfinite(pts[:, 0]) & np.isfinite(pts[:, 1]) & np.isfinite(pts[:, 2])]
    lo, hi = (pts.min(axis=0), pts.max(axis=0)) if len(pts) else (np.zeros(3), np.ones(3))
    centre = 0.5 * (lo + hi)
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 4 * airframe_extent, 0.5)
    view3d = rrb.Spatial3DView(
        origin="world", name="Formation (3D)",
        eye_controls=rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital,
                                       position=centre + radius * np.array([1.2, -1.6, 0.9]),
                                       look_target=centre, eye_up=[0.0, 0.0, 1.0]))
    wides = {wd.path: wd for wd in entities}

    def views(P: str, path: str) -> list[rrb.TimeSeriesView]:
        """One view per tag of the wide entity ``path``: its series, the others hidden."""
        wd = wides.get(path)
        if wd is None:
            return []
        return [rrb.TimeSeriesView(
            origin=f"{P}/{path}", contents="$origin", name=title,
            overrides={f"{P}/{path}": rr.SeriesLines.from_fields(
                visible_series=[c.view == tag for c in wd.cols])}) for tag, title in wd.views]

    def agent(i: int) -> rrb.Tabs:
        P = f"plots/quad_{i}"
        ts = rrb.TimeSeriesView
        tabs = [
            rrb.Grid(*views(P, "position"), name="Tracking", grid_columns=2),
            rrb.Grid(*views(P, "velocity"), *views(P, "attitude"), *views(P, "rates"),
                     name="Constraints", grid_columns=3),
            rrb.Vertical(*views(P, "disturbance"), name="Observers"),
            rrb.Grid(ts(origin=f"{P}/commands/thrust", name="thrust (held) + transmissions"),
                     ts(origin=f"{P}/commands/torque", name="torque (held) + transmissions"),
                     *views(P, "triggers"),
                     ts(origin=f"{P}/triggers/count", name="cumulative transmissions"),
                     name="Triggers", grid_columns=2),
            rrb.Vertical(*views(P, "barrier"), name="Barrier"),
            rrb.Grid(*views(P, "controller"),
                     *[ts(origin=f"{P}/controller/{k}", name=f"{k} (held)") for k in held],
                     name="Controller", grid_columns=3),
        ]
        return rrb.Tabs(*tabs, name=f"QUAD {i}", active_tab=0)

    counts = rrb.TimeSeriesView(origin="plots", contents="plots/*/triggers/count/**",
                                name="Transmissions, all agents")
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(view3d, counts, row_shares=[4, 1]),
            rrb.Tabs(*[agent(i) for i in range(N)], active_tab=0),
            column_shares=[3, 2]),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=True,
    )

