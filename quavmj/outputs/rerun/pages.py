"""The recording's pages: one blueprint per page (agent, tab, controller page, overview tab) with that page
active, and the views a blueprint shows (the viewer check opens every page with these, never by clicking)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun.blueprint as rrb
from rerun.blueprint.components import ContainerKind

from quavmj.outputs.rerun.recorder import Recorder
from quavmj.outputs.rerun.rows import (
    check_shapes,
)


def visible_views(bp: rrb.Blueprint) -> list[str]:
    """The origins of the views a blueprint shows when it opens (each Tabs container shows its
    active tab only)."""
    out: list[str] = []

    def walk(node) -> None:
        contents = getattr(node, "contents", None)
        if hasattr(node, "class_identifier"):  # a view
            out.append("/" + str(node.origin).strip("/"))
            return
        kids = list(contents or ())
        if getattr(node, "kind", None) == ContainerKind.Tabs and kids:
            active = node.active_tab if isinstance(node.active_tab, int) else 0
            kids = [kids[min(active, len(kids) - 1)]]
        for k in kids:
            walk(k)

    walk(bp.root_container)
    return out


def page_blueprints(run_dir: str | os.PathLike) -> list[tuple[str, str, rrb.Blueprint, list[str]]]:
    """One blueprint per page of a run's recording, each the saved layout with that page active:
    ``(key, what it shows, blueprint, origins of the views it shows)`` for every agent's every tab
    and Controller page, and each overview tab (with the network). From the run directory's
    ``timeseries.npz`` and ``scenario.toml``: the layout is made from the arrays as the run made
    it (its first quarter, as the runner's first window); the time-driven rate is the controller's
    call rate, read off the steps at which anything was sent. For ``experiments/viewer_check.py``,
    which sends each to the viewer instead of clicking a tab."""
    from math import gcd

    from quavmj.config.scenario import load_scenario

    d = Path(run_dir)
    sc = load_scenario(d / "scenario.toml")
    with np.load(d / "timeseries.npz") as z:
        arrays = {k: z[k] for k in z.files}
    T = len(arrays["t"])
    series = {k: v for k, v in arrays.items() if v.ndim and v.shape[0] == T or v.ndim == 1 and k.startswith("link_")}
    events = {k: v for k, v in arrays.items() if k not in series and k.startswith(("transmit_", "lost_", "link_lost"))}
    s, T, N = check_shapes(series)
    every, h = sc.output.log_every, sc.physics.timestep
    sent = np.flatnonzero(np.any([v.any(axis=1) for k, v in events.items() if k.startswith("transmit_")] or
                                 [np.zeros(1, bool)], axis=0))
    step = 0
    for k in sent[:5000]:
        step = gcd(step, int(k))
    control_hz = 1.0 / (max(step, 1) * h) if len(sent) > 1 else None
    tx = (lambda k0, k1: {k: v[k0:k1] for k, v in events.items()}) if events else None
    rec = Recorder(d / ".page_blueprints.rrd", N, decimation=sc.output.record_every, row_dt=every * h,
                   settle_s=min(sc.output.settle_s, sc.duration / 2), steps_per_row=every, transmissions=tx,
                   control_hz=control_hz)
    n = min(T, max(2, -(-T // 4)))  # the runner's first window: a quarter of the rows
    first = {k: v[:n] if v.ndim and v.shape[0] == T else v for k, v in s.items()}
    # the tabs, as the writer lays them out (the blueprint's own function decides what is shown)
    probe = rec._layout(first, n)
    agents = [c for c in probe.root_container.contents[1].contents]
    overview = probe.root_container.contents[0].contents[1]
    out = []
    for i, agent in enumerate(agents):
        for tab in agent.contents:
            pages = list(tab.contents) if tab.kind == ContainerKind.Tabs else [None]
            for j, pg in enumerate(pages):
                bp = rec._layout(first, n, agent_index=i, active_tab=tab.name, page=j)
                key = f"agent_{i}_{_slug(tab.name)}" + (f"_{_slug(pg.name)}" if pg is not None else "")
                what = f"agent {i} / {tab.name}" + (f" / page {pg.name}" if pg is not None else "")
                out.append((key, what, bp, visible_views(bp)))
    if getattr(overview, "kind", None) == ContainerKind.Tabs:
        for k, tab in enumerate(overview.contents):
            bp = rec._layout(first, n, overview_tab=k)
            out.append((f"overview_{k}", f"overview / {tab.name}", bp, visible_views(bp)))
    return out


def _slug(text: object) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in str(text)).strip("_")


