"""The ``neighbours`` stage: neighbour states over the network (``network.enabled``).

Every ``physics rate / network.neighbour_rate`` steps each agent broadcasts what it measures of
itself (``obs_pos``, ``obs_vel``: the exact state without ``[sensors]``); each in-edge i ← j of the
controller's graph is a link of ``network.neighbours`` (``quavmj.network.links``) with its own
stream. The receiving controller's :class:`~quavmj.controllers.interface.NeighbourChannel` holds
the last value received over each edge and its age; a link beyond range weighs 0 in the
consensus until it is back. Every step the stage checks whether the leader still reaches every
agent over the live links (Assumption 3) and logs ``link_age``, ``link_live``, ``tree_ok`` and each
link's cumulative packet counts ``link_sent``, ``link_delivered``, ``link_dropped`` (lost, out of
range, over capacity), which the recording turns into delivery ratios and loss events.

A controller without a ``neighbour_channel`` has no neighbour links: the stage then only counts
nothing (summary ``"neighbour_channel": "absent"``). O(N + E) per step, no allocation.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from quavmj.config.tables.sensing import every_of
from quavmj.controllers.interface import NeighbourChannel
from quavmj.network.connectivity import leader_reaches_all
from quavmj.network.links import (
    CAP,
    DELIVERED,
    SENT,
    LinkModel,
    Links,
    attempt,
    deliver,
    dropped,
    enqueue,
    link_model,
    link_stats,
    make_links,
    refill_tokens,
    take_token,
)
from quavmj.physics.random_streams import stream_keys
from quavmj.simulation.compose import build_graph
from quavmj.simulation.memory import log_zeros

__all__ = ["NeighbourState", "make", "neighbours", "series", "events", "summary"]

TAG = 16_101  # stream tag of the neighbour links


class NeighbourState(NamedTuple):
    """The neighbour channel's state: its links (one per in-edge), the controller's received arrays it
    writes in place, what each agent broadcast lately, and scratch."""

    model: LinkModel
    links: Links
    every: int  # steps between broadcasts
    shared: bool  # one capacity budget for the channel
    indptr: np.ndarray  # (N+1,) the controller's CSR in-edges
    indices: np.ndarray  # (E,)
    nb_pos: np.ndarray  # (E,3) the controller's received arrays (written in place)
    nb_vel: np.ndarray
    nb_age: np.ndarray
    nb_live: np.ndarray
    pin: np.ndarray  # (N,) leader pinning b_i
    hist: np.ndarray  # (H,N,6) what each agent broadcast at the last H steps
    dist: np.ndarray  # (E,) m, scratch
    sending: np.ndarray  # (N,) bool, scratch
    seen: np.ndarray  # (N,) bool, scratch
    tree: np.ndarray  # (6,) int64: ok, lost steps, first lost step, episode start, longest episode, episodes
    log_age: np.ndarray  # (T,E) s
    log_live: np.ndarray  # (T,E) bool
    log_tree: np.ndarray  # (T,) bool
    log_counts: np.ndarray  # (T,E,3) int32: cumulative sent, delivered, dropped per link
    lost: np.ndarray  # (steps,E) bool: the link's packet of that step never arrived (``link_lost``)


def make(run) -> NeighbourState:
    """The stage's state, once per run: the controller's ``neighbour_channel`` (none: no links) primed with
    the initial state, as if the first packet had arrived."""
    sc, w = run.sc, run.w
    n, h = sc.n, sc.physics.timestep
    model = link_model(sc.network.neighbours, h)
    every = every_of(sc.network.neighbour_rate, h)
    ch = getattr(run.controller, "neighbour_channel", None)
    if ch is None:  # no extension: no neighbour links (the controller reads the exact observation)
        ch = NeighbourChannel(np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)),
                              np.zeros(0), np.zeros(0), np.zeros(1, np.int64))
    indices = np.asarray(ch.indices, np.int64)
    e = len(indices)
    ch.pos[:] = w.obs_pos[indices]  # before the first packet: the initial state
    ch.vel[:] = w.obs_vel[indices]
    ch.age[:] = 0.0
    ch.live[:] = 1.0
    ch.on[0] = 1
    pin = np.ascontiguousarray(build_graph(sc).arrays()[1], dtype=float)
    rows = w.log_pos.shape[0]
    depth = model.max_delay + 2
    hist = np.zeros((depth, n, 6))
    return NeighbourState(
        model=model, links=make_links(model, stream_keys(sc.seed, TAG, e), every, n),
        every=every, shared=bool(sc.network.neighbours.capacity_shared),
        indptr=np.asarray(ch.indptr, np.int64), indices=indices, nb_pos=ch.pos, nb_vel=ch.vel, nb_age=ch.age,
        nb_live=ch.live, pin=pin, hist=hist, dist=np.zeros(e), sending=np.zeros(n, np.bool_),
        seen=np.zeros(n, np.bool_), tree=np.array([1, 0, -1, -1, 0, 0], np.int64),
        log_age=log_zeros((rows, e)), log_live=log_zeros((rows, e), dtype=np.bool_),
        log_tree=log_zeros((rows,), dtype=np.bool_), log_counts=log_zeros((rows, e, 3), dtype=np.int32),
        lost=np.zeros((sc.steps, e), np.bool_),
    )


@numba.njit(cache=True, inline="always")
def neighbours(k, w, st):
    """Broadcast, deliver, update what each controller holds of its in-neighbours; Assumption 3."""
    # inlined into the loop: hands the kernel only the fields it uses (a call with all of ``w`` copies it)
    return _neighbours_kernel(k, w.h, w.log_every, w.pos, w.obs_pos, w.obs_vel, st)


# Called, not inlined: compiled once (cached) and shared by every loop that enables it (pipeline.py, "Compile time")
@numba.njit(cache=True)
def _neighbours_kernel(k, h, log_every, pos, obs_pos, obs_vel, st):
    """The work of :func:`neighbours`, on the fields of ``w`` it hands over."""
    m, L = st.model, st.links
    indptr, indices, dist, live = st.indptr, st.indices, st.dist, st.nb_live
    hist, stats = st.hist, L.stats
    n = pos.shape[0]
    depth = hist.shape[0]
    r = k % depth
    for j in range(n):
        for c in range(3):
            hist[r, j, c] = obs_pos[j, c]
            hist[r, j, 3 + c] = obs_vel[j, c]
    changed = k == 0
    for i in range(n):  # range from the true positions
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            dx, dy, dz = pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1], pos[i, 2] - pos[j, 2]
            d = np.sqrt(dx * dx + dy * dy + dz * dz)
            dist[e] = d
            a = 0.0 if (m.range_kind != 0 and d > m.max_range) else 1.0
            if a != live[e]:
                live[e] = a
                changed = True
    refill_tokens(m, L.tokens)
    if k % st.every == 0:
        for j in range(n):
            st.sending[j] = take_token(m, L.tokens, 0 if st.shared else j)
        for e in range(indices.shape[0]):
            stats[e, SENT] += 1
            if not st.sending[indices[e]]:
                stats[e, CAP] += 1
                st.lost[k, e] = True
                continue
            before = dropped(stats, e)
            delay = attempt(m, L, e, dist[e])
            if delay >= 0:
                enqueue(L, e, k, delay)
            st.lost[k, e] = dropped(stats, e) > before
    for e in range(indices.shape[0]):
        s = deliver(L, e, k)
        if s >= 0:
            row, j = s % depth, indices[e]
            for c in range(3):
                st.nb_pos[e, c] = hist[row, j, c]
                st.nb_vel[e, c] = hist[row, j, 3 + c]
        held = L.held[e]
        st.nb_age[e] = (k - held) * h if held >= 0 else k * h
    tr = st.tree
    if changed:
        ok = leader_reaches_all(indptr, indices, live, st.pin, st.seen)
        if not ok and tr[0] == 1:  # a loss episode begins
            tr[3] = k
            tr[5] += 1
            if tr[2] < 0:
                tr[2] = k
        elif ok and tr[0] == 0:
            tr[4] = max(tr[4], k - tr[3])
        tr[0] = 1 if ok else 0
    if tr[0] == 0:
        tr[1] += 1
    if k % log_every == 0:
        row = k // log_every
        st.log_age[row] = st.nb_age
        for e in range(indices.shape[0]):
            st.log_live[row, e] = live[e] > 0
            st.log_counts[row, e, 0] = stats[e, SENT]
            st.log_counts[row, e, 1] = stats[e, DELIVERED]
            st.log_counts[row, e, 2] = dropped(stats, e)
        st.log_tree[row] = tr[0] == 1
    return 0


def series(run, st: NeighbourState, r0: int, r1: int) -> dict:
    """The stage's ``timeseries.npz`` arrays for log rows ``[r0, r1)``: each link's age, liveness and packet
    counts, the spanning-tree check, and the links' endpoints."""
    return {"link_age": st.log_age[r0:r1], "link_live": st.log_live[r0:r1], "tree_ok": st.log_tree[r0:r1],
            "link_sent": st.log_counts[r0:r1, :, 0], "link_delivered": st.log_counts[r0:r1, :, 1],
            "link_dropped": st.log_counts[r0:r1, :, 2], "link_to": np.repeat(np.arange(run.sc.n), np.diff(st.indptr)), "link_from": st.indices}


def events(run, st: NeighbourState, k_end: int) -> dict:
    """Every packet a link lost at its step: ``link_lost`` ``(k_end, E)`` bool, row k = step k (the
    logged ``link_dropped`` counts only at the logged rows)."""
    return {"link_lost": st.lost[:k_end]}


def summary(run, st: NeighbourState, k_end: int) -> tuple[dict, list[dict]]:
    """Run level: every link's counts and the spanning-tree losses; per agent: its in-links summed."""
    h, n = run.sc.physics.timestep, run.sc.n
    tr = st.tree
    longest = max(int(tr[4]), (k_end - int(tr[3])) if tr[0] == 0 else 0)
    links = []
    per_agent = []
    for i in range(n):
        mine = []
        for e in range(st.indptr[i], st.indptr[i + 1]):
            row = {"to": i, "from": int(st.indices[e]), **link_stats(st.links, e, k_end, h)}
            links.append(row)
            mine.append(row)
        per_agent.append({"neighbour_rx": {
            "links": len(mine), "sent": sum(x["sent"] for x in mine), "delivered": sum(x["delivered"] for x in mine),
            "dropped": sum(x["dropped"] for x in mine),
            "longest_gap_s": max((x["longest_gap_s"] for x in mine), default=None)}})
    tree = {"lost_s": int(tr[1]) * h, "episodes": int(tr[5]),
            "first_lost_s": int(tr[2]) * h if tr[2] >= 0 else None, "longest_loss_s": longest * h,
            "held_at_end": bool(tr[0] == 1)}
    absent = getattr(run.controller, "neighbour_channel", None) is None
    return {"network": {"neighbour_channel": "absent" if absent else "on", "neighbour_links": links,
                        "spanning_tree": tree}}, per_agent
