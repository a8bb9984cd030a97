"""The recording's saved blueprint: how the viewer arranges the entities when the file opens.

Left: the formation in 3D over the overview a reader of an event-triggered paper looks for first,
every transmission of every agent and loop on one time axis (and, with the network, the links'
delivery ratio and packet losses). Right: per-agent tabs. Every view queries entities the writer
logs (``tests/outputs/test_recording.py`` reads the blueprint back and checks it); a settled view shows
t >= the run's settle time so that start-up transients do not set its y-range.
"""

from __future__ import annotations

import numpy as np
import rerun.blueprint as rrb
from numpy.typing import NDArray

from quavmj.outputs.rerun.layout import Plot

__all__ = ["blueprint", "PAGE"]

#: Views per page of the Controller tab (a 2 x 2 grid stays readable at 1600 px).
PAGE = 4
TIME = "sim_time"


#: Where the eye sits relative to what it frames: from above and aside, ``radius`` away per unit.
EYE_DIRECTION = np.array([0.75, -1.05, 0.7])
#: A followed formation is framed this many times its half-extent away (trails and arrows fit).
FOLLOW_MARGIN = 2.5


def _camera(points: NDArray, airframe_extent: float, formation: NDArray | None = None) -> rrb.EyeControls3D:
    """An orbital eye from above and aside. With ``formation`` ((N, 3) the agents' places around
    the leader, ``points[0]`` the leader's first position) it frames the formation and follows the
    leader (``world/leader``): a fixed eye that framed the whole planned path lost the lowest quad
    at t ~ 20 s of the paper run. Else it frames ``points`` (where the formation will be)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if formation is not None and len(pts):
        f = np.asarray(formation, dtype=float).reshape(-1, 3)
        f = np.concatenate([f[np.isfinite(f).all(axis=1)], np.zeros((1, 3))])  # and the leader
        centre = pts[0] + 0.5 * (f.min(axis=0) + f.max(axis=0))
        radius = max(FOLLOW_MARGIN * float(np.linalg.norm(f.max(axis=0) - f.min(axis=0))) / 2, 4 * airframe_extent, 0.5)
        return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=centre + radius * EYE_DIRECTION,
                                 look_target=centre, eye_up=[0.0, 0.0, 1.0], tracking_entity="world/leader")
    lo, hi = (pts.min(axis=0), pts.max(axis=0)) if len(pts) else (np.zeros(3), np.ones(3))
    centre = 0.5 * (lo + hi)
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 4 * airframe_extent, 0.5)
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=centre + radius * EYE_DIRECTION,
                             look_target=centre, eye_up=[0.0, 0.0, 1.0])


def _page(j: int, n: int) -> str:
    """The label of the Controller page that starts at view j of n: "1-4", ..., "17" (one view)."""
    last = min(j + PAGE, n)
    return f"{j + 1}-{last}" if last > j + 1 else f"{j + 1}"


def blueprint(N: int, points: NDArray, airframe_extent: float, plots: list[Plot], held: list[str],
              settle_s: float | None = None, network: bool = False, active_tab: str | None = None,
              lost: bool = False, rates: tuple[str, ...] = (), control_hz: float | None = None,
              overview_tab: int = 0, agent_index: int = 0, page: int = 0,
              formation: NDArray | None = None) -> rrb.Blueprint:
    """The default layout (module docstring). ``points`` (K, 3): where the formation will be;
    ``held``: the generic held arrays (``plots/quad_i/controller/<key>``); ``network``: the run
    logged its links (``network``); ``active_tab``: the agent tab each agent opens on; ``lost``: the
    raster marks the command packets a radio lost; ``rates``: the loops whose transmission rate
    is logged (``plots/transmission_rate/<loop>``), shown under the raster, each titled with its
    window and the time-driven rate ``control_hz`` (a transmission at every controller call);
    ``overview_tab``: the tab the overview under the 3D view opens on (with the network);
    ``agent_index``, ``page``: the agent and the Controller page shown (one blueprint a page is how
    ``experiments/viewer_check.py`` opens every page without a click); ``formation``: the agents'
    places around the leader, ``points[0]`` the leader's first position: the eye follows the leader."""
    settled, settled_axis = None, None
    if settle_s:  # the data queried (so the y-range) and the x-axis shown: the viewer takes each apart
        start, end = rrb.TimeRangeBoundary.absolute(seconds=float(settle_s)), rrb.TimeRangeBoundary.infinite()
        settled = rrb.VisibleTimeRange(TIME, start=start, end=end)
        settled_axis = rrb.TimeAxis(view_range=rrb.TimeRange(start=start, end=end))

    def ts(origin: str, name: str, settle: bool = False, y_range=None, legend: bool | None = True) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(
            origin=origin, name=name, time_ranges=settled if settle else None,
            axis_x=settled_axis if settle else None,
            axis_y=rrb.ScalarAxis(range=y_range) if y_range else None,
            plot_legend=rrb.PlotLegend(rrb.components.Corner2D.RightTop, visible=legend))

    def views(P: str, prefix: str) -> list[rrb.TimeSeriesView]:
        return [ts(f"{P}/{p.path}", title, s, p.y_range, p.legend) for p in plots if p.path.startswith(prefix)
                for title, s in p.views]

    def agent(i: int) -> rrb.Tabs:
        P = f"plots/quad_{i}"
        controller = views(P, "controller/") + [ts(f"{P}/controller/{k}", f"{k} (held), settled", True) for k in held]
        pages = [rrb.Grid(*controller[j:j + PAGE], grid_columns=2, name=_page(j, len(controller)))
                 for j in range(0, len(controller), PAGE)]
        tabs = [
            rrb.Vertical(*views(P, "tracking/"), name="Tracking"),
            rrb.Grid(*views(P, "constraints/"), name="Constraints", grid_columns=2),
            rrb.Grid(*views(P, "observers/"), name="Observers", grid_columns=2),
            rrb.Grid(*views(P, "triggers/position"), *views(P, "triggers/attitude"),
                     ts(f"{P}/commands/thrust", "thrust held by the airframe (N), settled", True),
                     ts(f"{P}/commands/torque", "torque held by the airframe (N m), settled", True),
                     # one view a loop: the attitude loop's ~30000 flattened the position loop's ~1000
                     ts(f"{P}/triggers/count/position", "position loop: cumulative transmissions"),
                     ts(f"{P}/triggers/count/attitude", "attitude loop: cumulative transmissions"),
                     name="Triggers", grid_columns=2),
            rrb.Vertical(*views(P, "barrier/"), name="Barrier"),
        ]
        if pages:
            tabs.append(rrb.Tabs(*pages, name="Controller", active_tab=min(page, len(pages) - 1)))
        tabs = [t for t in tabs if t.contents]
        names = [t.name for t in tabs]
        return rrb.Tabs(*tabs, name=f"agent {i} (QUAV {i + 1})", active_tab=names.index(active_tab) if active_tab in names else 0)

    if not network:
        raster = ts("plots/transmissions", "Transmissions: agent i at y = i, position loop above (+0.2), attitude below "
                    "(-0.2), in the agent's colour" + ("; x: a command packet lost" if lost else ""), legend=False)
    else:  # three tabs' labels in half the window (the viewer showed a long first label and no third tab)
        raster = ts("plots/transmissions", "Transmissions (y = agent; position +0.2, attitude -0.2"
                    + ("; x: lost)" if lost else ")"), legend=False)
    from quavmj.outputs.rerun.plots import RATE_WINDOW_S

    # settled: the position loop's start-up (~350/s, then ~15/s) set the range; a title the viewer
    # does not cut (it showed "position loop: transmissions/s (last 1 s; time" of a longer one)
    driven = f"; time-driven {control_hz:.0f}" if control_hz else ""
    rate_views = [ts(f"plots/transmission_rate/{grp}", f"{grp}/s, settled ({RATE_WINDOW_S:g} s{driven})", True)
                  for grp in rates]
    overview = [raster]
    if network:
        overview += [ts("plots/network/delivery", "Link delivery (last 1 s)"),
                     ts("plots/network/losses", "Link losses (y = link)")]
    view3d = rrb.Spatial3DView(origin="world", name="Formation (3D)", eye_controls=_camera(points, airframe_extent, formation),
                               overrides={"world/constraints": rrb.EntityBehavior(visible=False)})
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(view3d, rrb.Tabs(*overview, active_tab=overview_tab) if network else raster,
                         *([rrb.Horizontal(*rate_views)] if rate_views else []),
                         row_shares=[3, 2, 2] if rate_views else [3, 2]),
            rrb.Tabs(*[agent(i) for i in range(N)], active_tab=agent_index if 0 <= agent_index < N else 0),
            column_shares=[1, 1]),
        rrb.TimePanel(timeline=TIME, state="collapsed"),  # the time bar only: the plots get its streams' rows
        collapse_panels=True,
    )
