"""The ``command_link`` stage: commands over a radio (``network.command_link = "radio"``).

At a control step every loop l of agent i that transmits (``w.transmitted[i, l]``, the flags the
runner counts) sends one packet from the controller to agent i's actuator over link ``i·L + l``
of ``network.commands``; it carries the parts of the command the controller's ``loop_outputs``
names for that loop (left out: the whole command; a controller without loops sends the whole
command at every call; with ``network.commands.mode = "stream"`` every loop sends its latest command
at every call, transmitted or not). The actuator holds the last command it received (``rx_thrust``,
``rx_torque``, which the actuation stage applies); before its first packet it holds hover thrust
``m g`` and zero torque. The capacity budget is per agent (all its loops), or shared.
Logs ``rx_thrust``, ``rx_torque``, ``delivered_<loop>`` and ``dropped_<loop>`` (each agent's cumulative
count of that loop's packets lost, out of range or over capacity, at the logged rows) and, at full
rate, ``lost_<loop>`` (:func:`events`: each lost packet at its step, the recording's loss markers).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from quavmj.config.schema import ConfigError
from quavmj.network.links import (
    CAP,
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
from quavmj.simulation.memory import log_zeros

__all__ = ["CommandState", "make", "command_link", "series", "events", "summary", "WRITES", "loop_names"]

TAG = 16_201  # stream tag of the command links
WRITES = ("rx_thrust", "rx_torque")
IMPLICIT = "command"  # the one loop of a controller that names none


class CommandState(NamedTuple):
    """The command link's state: its links (one per agent and loop), the controller's recent commands (the
    links' delay reaches back into them), and the logs."""

    model: LinkModel
    links: Links  # E = N·L links, e = i·L + l
    implicit: bool  # the controller has no loops, or mode = "stream": send at every call
    shared: bool
    carries: np.ndarray  # (L,2) bool: loop l carries the thrust, the torque
    hist_thrust: np.ndarray  # (H,N) what the controller commanded at the last H steps
    hist_torque: np.ndarray  # (H,N,3)
    log_thrust: np.ndarray  # (T,N) the command as received
    log_torque: np.ndarray  # (T,N,3)
    log_delivered: np.ndarray  # (T,N,L) bool
    log_dropped: np.ndarray  # (T,N,L) int32, cumulative
    lost: np.ndarray  # (L,steps,N) bool, loop l's packet of that step never arrived (``lost_<loop>``)


def loop_names(controller) -> tuple[str, ...]:
    """The controller's loops, or the one implicit loop of a controller that has none (it sends the whole
    command)."""
    return tuple(getattr(controller, "loops", ())) or (IMPLICIT,)


def _carries(controller, loops: tuple[str, ...]) -> np.ndarray:
    outputs = getattr(controller, "loop_outputs", None) or {}
    out = np.ones((len(loops), 2), np.bool_)
    for l, loop in enumerate(loops):
        parts = tuple(outputs.get(loop, ("thrust", "torque")))
        if not parts or any(p not in ("thrust", "torque") for p in parts):
            raise ConfigError("controller.loop_outputs", f"loop {loop!r}: expected parts of ('thrust', 'torque'), "
                              f"got {parts!r}")
        out[l] = ("thrust" in parts, "torque" in parts)
    return out


def make(run) -> CommandState:
    """The stage's state, once per run; also sets the actuator's held command to hover thrust ``m g`` and
    zero torque until the first packet."""
    sc, w = run.sc, run.w
    n, h = sc.n, sc.physics.timestep
    model = link_model(sc.network.commands, h)
    loops = loop_names(run.controller)
    # stream mode: every loop's latest command at every call, as for a controller without loops
    implicit = not getattr(run.controller, "loops", ()) or sc.network.commands.mode == "stream"
    e = n * len(loops)
    depth = model.max_delay + 2
    w.rx_thrust[:] = w.mass * float(sc.physics.gravity)  # hover until the first packet
    w.rx_torque[:] = 0.0
    rows = w.log_pos.shape[0]
    return CommandState(
        model=model, links=make_links(model, stream_keys(sc.seed, TAG, e), w.control_every, n),
        implicit=bool(implicit), shared=bool(sc.network.commands.capacity_shared),
        carries=_carries(run.controller, loops), hist_thrust=np.zeros((depth, n)), hist_torque=np.zeros((depth, n, 3)),
        log_thrust=log_zeros((rows, n)), log_torque=log_zeros((rows, n, 3)),
        log_delivered=log_zeros((rows, n, len(loops)), dtype=np.bool_),
        log_dropped=log_zeros((rows, n, len(loops)), dtype=np.int32),
        lost=np.zeros((len(loops), sc.steps, n), np.bool_),  # loop first: each loop's (steps, N) a view
    )


@numba.njit(cache=True, inline="always")
def command_link(k, w, st):
    """Send the transmitting loops' packets, deliver what is due, hold the last received command."""
    # inlined into the loop: hands the kernel only the fields it uses (a call with all of ``w`` copies it)
    return _command_link_kernel(k, w.control_every, w.log_every, w.thrust, w.torque, w.transmitted, w.rx_thrust,
                                w.rx_torque, st)


# Called, not inlined: compiled once (cached) and shared by every loop that enables it (pipeline.py, "Compile time")
@numba.njit(cache=True)
def _command_link_kernel(k, control_every, log_every, thrust, torque, transmitted, rx_thrust, rx_torque, st):
    """The work of :func:`command_link`, on the fields of ``w`` it hands over."""
    m, L = st.model, st.links
    stats, carries = L.stats, st.carries
    n, nl = thrust.shape[0], carries.shape[0]
    depth = st.hist_thrust.shape[0]
    r = k % depth
    st.hist_thrust[r] = thrust
    st.hist_torque[r] = torque
    refill_tokens(m, L.tokens)
    if k % control_every == 0:
        for i in range(n):
            for l in range(nl):
                if st.implicit or transmitted[i, l] > 0.5:
                    e = i * nl + l
                    stats[e, SENT] += 1
                    if not take_token(m, L.tokens, 0 if st.shared else i):
                        stats[e, CAP] += 1
                        st.lost[l, k, i] = True
                        continue
                    before = dropped(stats, e)
                    delay = attempt(m, L, e, 0.0)
                    if delay >= 0:
                        enqueue(L, e, k, delay)
                    st.lost[l, k, i] = dropped(stats, e) > before
    log = k % log_every == 0
    row = k // log_every
    for i in range(n):
        for l in range(nl):
            e = i * nl + l
            s = deliver(L, e, k)
            if log:
                st.log_delivered[row, i, l] = s >= 0
                st.log_dropped[row, i, l] = dropped(stats, e)
            if s < 0:
                continue
            if carries[l, 0]:
                rx_thrust[i] = st.hist_thrust[s % depth, i]
            if carries[l, 1]:
                for c in range(3):
                    rx_torque[i, c] = st.hist_torque[s % depth, i, c]
    if log:
        st.log_thrust[row] = rx_thrust
        st.log_torque[row] = rx_torque
    return 0


def series(run, st: CommandState, r0: int, r1: int) -> dict:
    """The stage's ``timeseries.npz`` arrays for log rows ``[r0, r1)``: the command as received and each
    loop's delivered and dropped packets."""
    out = {"rx_thrust": st.log_thrust[r0:r1], "rx_torque": st.log_torque[r0:r1]}
    for l, loop in enumerate(loop_names(run.controller)):
        out[f"delivered_{loop}"] = st.log_delivered[r0:r1, :, l]
        out[f"dropped_{loop}"] = st.log_dropped[r0:r1, :, l]
    return out


def events(run, st: CommandState, k_end: int) -> dict:
    """Every lost command packet at its step: ``lost_<loop>`` ``(k_end, N)`` bool, row k = step k
    (the logged ``dropped_<loop>`` counts only at the logged rows: several losses between two rows
    would be one, and those after the last row none)."""
    return {f"lost_{loop}": st.lost[l, :k_end]
            for l, loop in enumerate(loop_names(run.controller))}


def summary(run, st: CommandState, k_end: int) -> tuple[dict, list[dict]]:
    """Per agent and loop: what reached the actuator (merged into the ``events`` of each loop)."""
    h, n = run.sc.physics.timestep, run.sc.n
    loops = loop_names(run.controller)
    per_agent = []
    for i in range(n):
        ev = {}
        for l, loop in enumerate(loops):
            row = link_stats(st.links, i * len(loops) + l, k_end, h)
            row.pop("sent")  # the transmissions, counted by the runner for every controller
            ev[loop] = row
        per_agent.append({"events": ev})
    return {"command_link": "radio"}, per_agent
