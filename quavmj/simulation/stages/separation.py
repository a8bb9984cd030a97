"""The separation stage (``physics.collisions``, on by default for rotor airframes): the minimum
distance between agents and the quad-quad contacts, as events.

MuJoCo makes the contacts (each quad has a collision ellipsoid of its preset's size, see
quavmj.physics.scene); one ``contact`` sensor per agent (``subtree1`` = the quad) reports whether it
touches anything. A contact that starts is an event: (time, the agent, the nearest other agent
— its partner —, their relative speed). The minimum COM distance over all pairs is tracked every
step (O(N^2)). ``contact (T, N)`` in the npz (and the recording) marks the steps an agent touches
another.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from quavmj.simulation.memory import log_zeros

__all__ = ["SeparationState", "make", "separation", "series", "summary"]

#: Contact events kept per run (more are counted, not stored).
MAX_EVENTS = 10_000


class SeparationState(NamedTuple):
    """The separation stage's state: the contact sensors, ongoing contacts, the minimum distance so far and
    the contact events."""

    sensordata: np.ndarray  # MjData.sensordata (view)
    sensor_adr: np.ndarray  # (N,) int64, each agent's contact sensor ("found")
    touching: np.ndarray  # (N,) int64, the partner of an ongoing contact, -1 if none
    min_dist: np.ndarray  # (2,) the minimum COM distance so far [m] and the step it happened
    events: np.ndarray  # (MAX_EVENTS, 4) step, agent, partner, relative speed [m/s]
    n_events: np.ndarray  # (1,) int64
    log_contact: np.ndarray  # (T,N) 1.0 where the agent touches another quad at that step


def make(run) -> SeparationState:
    """The stage's state from the scene's contact sensors, once per run."""
    scene = run.scene
    adr = np.asarray(scene.contact_sensor_adr, dtype=np.int64)
    n = run.sc.n
    return SeparationState(scene.data.sensordata, adr, np.full(n, -1, np.int64), np.array([np.inf, -1.0]),
                           np.zeros((MAX_EVENTS, 4)), np.zeros(1, np.int64),
                           log_zeros((run.w.log_pos.shape[0], n)))


@numba.njit(cache=True, inline="always")
def separation(k, w, st):
    """Minimum distance so far; a contact that starts is an event."""
    # inlined into the loop: hands the kernel only the fields it uses (a call with all of ``w`` copies it)
    return _separation_kernel(k, w.log_every, w.pos, w.vel, st)


# Called, not inlined: compiled once (cached) and shared by every loop that enables it (pipeline.py, "Compile time")
@numba.njit(cache=True)
def _separation_kernel(k, log_every, pos, vel, st):
    """The work of :func:`separation`, on the fields of ``w`` it hands over. Reads the contacts
    MuJoCo found in the previous step\'s forward pass (the state this step starts from)."""
    n = pos.shape[0]
    best = st.min_dist[0] ** 2  # compared squared: the root only for a new minimum
    for i in range(n):
        for j in range(i + 1, n):
            d2 = (pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2 + (pos[i, 2] - pos[j, 2]) ** 2
            if d2 < best:
                best = d2
                st.min_dist[0], st.min_dist[1] = np.sqrt(d2), k
    for i in range(n):
        if st.sensordata[st.sensor_adr[i]] > 0.0:
            if st.touching[i] >= 0:
                continue
            partner, nearest = -1, np.inf
            for j in range(n):
                if j != i:
                    d = (pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2 + (pos[i, 2] - pos[j, 2]) ** 2
                    if d < nearest:
                        partner, nearest = j, d
            st.touching[i] = partner
            if partner >= 0 and st.touching[partner] == i:  # the pair's event is already recorded
                continue
            e = st.n_events[0]
            if e < st.events.shape[0]:
                st.events[e, 0], st.events[e, 1], st.events[e, 2] = k, i, partner
                st.events[e, 3] = np.sqrt((vel[i, 0] - vel[partner, 0]) ** 2 + (vel[i, 1] - vel[partner, 1]) ** 2
                                          + (vel[i, 2] - vel[partner, 2]) ** 2) if partner >= 0 else 0.0
            st.n_events[0] = e + 1
        else:
            st.touching[i] = -1
    if k % log_every == 0:
        row = k // log_every
        for i in range(n):
            st.log_contact[row, i] = 1.0 if st.touching[i] >= 0 else 0.0
    return 0


def series(run, st: SeparationState, r0: int, r1: int) -> dict[str, np.ndarray]:
    """The stage's ``timeseries.npz`` array for log rows ``[r0, r1)``: ``contact``."""
    return {"contact": st.log_contact[r0:r1]}


def summary(run, st: SeparationState, k_end: int) -> tuple[dict, list[dict]]:
    """The collisions for ``summary.json``: the count, the events (time, agents, relative speed [m/s]), the
    minimum distance [m] and when; each agent's contacts."""
    h = run.sc.physics.timestep
    count = int(st.n_events[0])
    kept = st.events[:min(count, MAX_EVENTS)]
    events = [{"t": float(e[0] * h), "agents": [int(e[1]), int(e[2])], "relative_speed": float(e[3])} for e in kept]
    d, step = st.min_dist
    per_agent = [{"contacts": int(((kept[:, 1] == i) | (kept[:, 2] == i)).sum())} for i in range(run.sc.n)]
    return {"collisions": {"count": count, "events": events,
                           "min_distance_m": float(d) if np.isfinite(d) else None,
                           "min_distance_t": float(step * h) if step >= 0 else None}}, per_agent
