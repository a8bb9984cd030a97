"""The formation's tables: ``[agents]`` (number, offsets, initial states, per-agent mass and inertia), ``[graph]``
(the leader graph) and ``[constraints]`` (the state bounds every run is judged against)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from quavmj.config.schema import Array, ConfigError, Needs, key
from quavmj.controllers.constraints import PAPER_HALF_WIDTH, Bound, ConstraintGroup

PAPER_OFFSETS = ((1.0, -1.0, 0.0), (-1.0, 1.0, 0.0), (2.0, -2.0, 0.0), (-2.0, 2.0, 0.0))


#: The paper's desired yaw ψ_d [rad] (controllers/README.md §3), the formation controller's default.
PAPER_YAW_D = 0.5


def _agent_array(value: Any, n: int, tail: tuple[int, ...], name: str, broadcast: bool = True) -> np.ndarray:
    """Broadcast a scenario value to ``(N, *tail)`` (only checked when not ``broadcast``); the error
    names the field and the shape."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:  # ragged or non-numeric: the user's value, not a bug
        raise ConfigError(name, f"expected numbers of shape {list((n, *tail))}: {str(err).splitlines()[0]}") from None
    want = (n, *tail)
    if not broadcast:
        if arr.shape != want:
            raise ConfigError(name, f"expected one value per agent, shape {list(want)}, got {list(arr.shape)}")
        return np.array(arr)
    if arr.shape == tail:
        arr = np.broadcast_to(arr, want)
    if arr.shape != want:
        raise ConfigError(name, f"expected shape {list(want)} (or {list(tail)} for all agents), got {list(arr.shape)}")
    return np.array(arr)


@dataclass(frozen=True)
class Agents:
    """N agents: formation offsets chi_i and initial states (default p_i(0) = chi_i, at rest)."""

    n: int = key(4, doc="number of agents N")
    offsets: Array = key(PAPER_OFFSETS, unit="m", shape="(N,3)", doc="formation offsets chi_i: agent i's reference "
                         "is the leader's position + chi_i")
    init_pos: Array | None = key(None, unit="m", shape="(N,3) or (3,)", shown="the offsets (at t = 0 the leader "
                                 "is at [0, 0.5, 0] in the paper)", doc="initial positions")
    init_vel: Array | None = key(None, unit="m/s", shape="(N,3) or (3,)", shown="at rest", doc="initial velocities")
    init_euler: Array | None = key(None, unit="rad", shape="(N,3) or (3,)", shown="level, yaw 0",
                                   doc="initial ZYX Euler angles (roll, pitch, yaw)")
    init_omega: Array | None = key(None, unit="rad/s", shape="(N,3) or (3,)", shown="at rest",
                                   doc="initial body rates")
    mass: Array | None = key(None, unit="kg", shape="(N,) or ()", shown="airframe.mass", doc="per-agent masses")
    inertia: Array | None = key(None, unit="kg m^2", shape="(N,3) or (3,)", shown="airframe.inertia",
                                doc="per-agent inertia diagonals")
    yaw_d: Array | None = key(None, unit="rad", shape="(N,) or ()", shown="0.5 (the paper's psi_d)",
                              doc="desired yaw of each agent, given to a plug-in controller (Formation.yaw_d); "
                                  "the built-in controllers take controller.psi_d")

    def __post_init__(self):
        if self.n < 1:
            raise ConfigError("n", f"must be >= 1, got {self.n}")
        # no broadcasting here: one offset for all would put every agent in one place
        _agent_array(self.offsets, self.n, (3,), "offsets", broadcast=False)
        for name in ("init_pos", "init_vel", "init_euler", "init_omega", "inertia"):
            if getattr(self, name) is not None:
                _agent_array(getattr(self, name), self.n, (3,), name)
        if self.mass is not None:
            mass = _agent_array(self.mass, self.n, (), "mass")
            if not (mass > 0).all():
                i = int(np.argmax(~(mass > 0)))
                raise ConfigError(f"mass[{i}]", f"must be > 0 kg, got {mass[i]}")
        if self.yaw_d is not None:
            yaw = _agent_array(self.yaw_d, self.n, (), "yaw_d")
            if (yaw == PAPER_YAW_D).all():  # written out at its default (dump_scenario): the default
                object.__setattr__(self, "yaw_d", None)
        if self.inertia is not None:
            inertia = _agent_array(self.inertia, self.n, (3,), "inertia")
            if not (inertia > 0).all():
                i = int(np.argwhere(~(inertia > 0))[0][0])
                raise ConfigError(f"inertia[{i}]", f"must be > 0 kg m^2, got {inertia[i].tolist()}")


@dataclass(frozen=True)
class Graph:
    """Communication graph: ``adjacency[i][j] > 0`` means agent i receives agent j's state,
    ``pinning[i] > 0`` that i receives the leader. ``kind = "paper"`` is controllers/README.md §4;
    ``"chain"`` is L -> 0 -> 1 -> ... ; ``"tree"`` a directed binary tree rooted at agent 0
    (depth log2 N, for large formations); ``"custom"`` takes the two arrays."""

    kind: Literal["paper", "chain", "tree", "custom"] = key(
        "paper", doc="paper (4 agents), chain (L -> 0 -> 1 ...), tree (binary, rooted at agent 0) or custom")
    adjacency: Array | None = key(None, shape="(N,N)", shown="from kind",
                                  doc="a_ij > 0: agent i receives agent j's state (kind = custom)",
                                  needs=Needs("kind", ("custom",)))
    pinning: Array | None = key(None, shape="(N,)", shown="from kind", doc="b_i > 0: agent i receives the leader's "
                                "state (kind = custom)", needs=Needs("kind", ("custom",)))
    allow_cycles: bool = key(False, doc="accept a graph with cycles (they make the formation oscillate)")


@dataclass(frozen=True)
class Constraints:
    """State constraints (controllers/README.md §3). ``position`` bounds are *relative to each agent's
    reference* y_i^d = y0 + chi_i (so a box centred on it is symmetric); the others are absolute."""

    position: ConstraintGroup = key(ConstraintGroup(
        upper=Bound(const=PAPER_HALF_WIDTH), lower=Bound(const=tuple(-v for v in PAPER_HALF_WIDTH))
    ), unit="m", doc="position bounds, relative to each agent's reference")
    velocity: ConstraintGroup = key(ConstraintGroup(
        upper=Bound(const=4.0, sin_amp=1.0, sin_freq=0.4), lower=Bound(const=-4.0, sin_amp=-1.0, sin_freq=0.4)
    ), unit="m/s", doc="velocity bounds")
    attitude: ConstraintGroup = key(ConstraintGroup(
        upper=Bound(const=(math.pi / 6, math.pi / 6, math.pi)),
        lower=Bound(const=(-math.pi / 6, -math.pi / 6, -math.pi)),
    ), unit="rad", doc="ZYX Euler angle bounds")
    rate: ConstraintGroup = key(ConstraintGroup(
        upper=Bound(const=4.0, exp_amp=10.0, exp_rate=1.0), lower=Bound(const=-4.0, exp_amp=-10.0, exp_rate=1.0)
    ), unit="rad/s", doc="body rate bounds")


