"""Which topics a run becomes, under which names, and each message's fields from the log.

A *topic profile* names the agents' namespaces: ``crazyswarm2`` (``/cf1`` … ``/cfN``, the names of
Crazyswarm2's ``crazyflies.yaml``) or ``px4`` (``/px4_1`` …, PX4's multi-vehicle namespaces; the
message types stay the standard ROS 2 ones, in the ENU/FLU frames below, not ``px4_msgs``). Agent
``i`` of ``timeseries.npz`` (0-based) is ``cf<i+1>``, the paper's QUAV ``i+1``.

Frames: ``world`` (quavmj's world frame: right-handed, z up, gravity along -z) is the root; each
agent's body frame ``cf<i>`` (x forward, z up through the rotors: FLU) is its child, published on
``/tf`` at every logged row. See docs/recordings/mcap.md for the table of topics.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from quavmj.errors import QuavmjError
from quavmj.outputs.mcap import cdr

__all__ = [
    "LINK_FIELDS",
    "MARGIN_GROUPS",
    "PROFILES",
    "RunInfo",
    "Topic",
    "TopicProfile",
    "UnknownProfile",
    "Window",
    "build_topics",
    "profile",
]


class UnknownProfile(QuavmjError, ValueError):
    """A topic profile that does not exist; the message lists those that do."""


@dataclass(frozen=True)
class TopicProfile:
    """A naming scheme for the agents' namespaces (``crazyswarm2``: ``/cf1`` …, ``px4``: ``/px4_1`` …)."""

    name: str
    prefix: str  # an agent's namespace is prefix + (i + 1)

    def agent(self, i: int) -> str:
        """Agent ``i``'s namespace (0-based ``i``, 1-based name, as the paper numbers the QUAVs)."""
        return f"{self.prefix}{i + 1}"


PROFILES = {"crazyswarm2": TopicProfile("crazyswarm2", "cf"), "px4": TopicProfile("px4", "px4_")}


def profile(name: str) -> TopicProfile:
    """The profile called ``name``; :class:`UnknownProfile` listing the known ones otherwise."""
    if name not in PROFILES:
        raise UnknownProfile(f"unknown topic profile {name!r} (known: {', '.join(PROFILES)})")
    return PROFILES[name]


#: margin topic name -> (timeseries group, state array)
MARGIN_GROUPS = {"position": ("p1", "pos"), "velocity": ("p2", "vel"), "attitude": ("att1", "euler"),
                 "rate": ("att2", "omega")}
#: the values of a neighbour link's message, in order
LINK_FIELDS = ("link_sent", "link_delivered", "link_dropped", "link_age", "link_live")


@dataclass(frozen=True)
class RunInfo:
    """What the export needs to know of a run besides its arrays."""

    n: int
    h: float  # s, physics step
    log_every: int  # physics steps per logged row
    control_every: int  # physics steps per controller call
    steps: int  # physics steps simulated (the full-rate arrays' length)
    loops: tuple[str, ...]  # the controller's loops (transmit_<loop>)
    keys: frozenset[str]  # the arrays the run logged
    link_from: np.ndarray | None = None  # (E,) the neighbour links j -> i, when a network is simulated
    link_to: np.ndarray | None = None

    @property
    def rows(self) -> int:
        """Logged rows of the run: ``ceil(steps / log_every)``."""
        return -(-self.steps // self.log_every)

    def ns(self, k: np.ndarray) -> np.ndarray:
        """Simulated time of steps ``k`` in integer nanoseconds."""
        return np.rint(np.asarray(k, np.float64) * (self.h * 1e9)).astype(np.uint64)


@dataclass
class Window:
    """Rows [r0, r1) and physics steps [k0, k1) of a run, read once each from ``source``."""

    info: RunInfo
    source: object
    r0: int
    r1: int
    _rows: dict[str, np.ndarray] = field(default_factory=dict)
    _derived: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def k0(self) -> int:
        """The window's first physics step."""
        return self.r0 * self.info.log_every

    @property
    def k1(self) -> int:
        """The window's end physics step (exclusive), cut at the run's last step."""
        return min(self.r1 * self.info.log_every, self.info.steps)

    def row_steps(self) -> np.ndarray:
        """The physics step of each logged row of the window, ``(R,)`` int64 (a message's time)."""
        return np.arange(self.r0, self.r1, dtype=np.int64) * self.info.log_every

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._rows:
            full_rate = key.startswith("transmit_")
            a, b = (self.k0, self.k1) if full_rate else (self.r0, self.r1)
            self._rows[key] = self.source.rows(key, a, b)
        return self._rows[key]

    def xyzw(self) -> np.ndarray:
        """The logged quaternions (w x y z) as ROS orders them (x y z w), (R, N, 4)."""
        if "xyzw" not in self._derived:
            self._derived["xyzw"] = self["quat"][..., [1, 2, 3, 0]]
        return self._derived["xyzw"]

    def body_vel(self) -> np.ndarray:
        """The world-frame velocity in each agent's body frame (nav_msgs/Odometry's twist frame)."""
        if "body_vel" not in self._derived:
            q, v = self["quat"], self["vel"]
            w, x, y, z = (q[..., j] for j in range(4))
            vx, vy, vz = (v[..., j] for j in range(3))
            # R^T v with R the body-to-world rotation of the unit quaternion q
            out = np.empty_like(v)
            out[..., 0] = (1 - 2 * (y * y + z * z)) * vx + 2 * (x * y + w * z) * vy + 2 * (x * z - w * y) * vz
            out[..., 1] = 2 * (x * y - w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z + w * x) * vz
            out[..., 2] = 2 * (x * z + w * y) * vx + 2 * (y * z - w * x) * vy + (1 - 2 * (x * x + y * y)) * vz
            self._derived["body_vel"] = out
        return self._derived["body_vel"]

    def margin(self, group: str, state: str) -> np.ndarray:
        """The constraint margin ``min(hi - x, x - lo)`` of ``group`` on ``state``, per axis (negative:
        violated), computed once per window."""
        key = f"margin:{group}"
        if key not in self._derived:
            x = self[state]
            self._derived[key] = np.minimum(self[f"hi_{group}"] - x, x - self[f"lo_{group}"])
        return self._derived[key]


#: A topic's messages in a window: (physics steps (M,), {field: (M, ...) values}).
Messages = tuple[np.ndarray, dict[str, np.ndarray]]


@dataclass
class Topic:
    """One topic of the export: its ROS type and CDR layout, how its messages come from a window, at which
    rate, and how many were written (their sequence numbers)."""

    name: str
    msgtype: str  # pkg/Type
    layout: cdr.Layout
    messages: Callable[[Window], Messages]
    rate: str  # "row" (every logged row), "control" (every controller call) or "event"
    count: int = 0  # messages written so far (their sequence numbers)


def _rows(fields: Callable[[Window], dict[str, np.ndarray]]) -> Callable[[Window], Messages]:
    return lambda win: (win.row_steps(), fields(win))


def _force(thrust: np.ndarray) -> np.ndarray:
    out = np.zeros((thrust.shape[0], 3))
    out[:, 2] = thrust
    return out


def _stack(*cols: np.ndarray) -> np.ndarray:
    return np.stack([np.asarray(c, np.float64) for c in cols], axis=-1)


def build_topics(info: RunInfo, prof: TopicProfile) -> list[Topic]:
    """Every topic of the run, in the order its messages are written at one instant."""
    keys = info.keys
    names = [prof.agent(i) for i in range(info.n)]
    topics = [Topic("/clock", "rosgraph_msgs/Clock", cdr.clock(), _clock(info), "control")]

    def tf_fields(win: Window) -> dict[str, np.ndarray]:
        out = {}
        for j in range(info.n):
            out[f"t{j}_translation"] = win["pos"][:, j]
            out[f"t{j}_rotation"] = win.xyzw()[:, j]
        return out

    topics.append(Topic("/tf", "tf2_msgs/TFMessage", cdr.tf_message("world", names), _rows(tf_fields), "row"))
    topics.append(Topic("/leader/reference", "geometry_msgs/PointStamped", cdr.point_stamped("world"),
                        _rows(lambda w: {"point": w["leader"]}), "row"))
    topics.append(Topic("/leader/velocity", "geometry_msgs/Vector3Stamped", cdr.vector3_stamped("world"),
                        _rows(lambda w: {"vector": w["leader_vel"]}), "row"))
    for i, a in enumerate(names):
        topics += [
            Topic(f"/{a}/pose", "geometry_msgs/PoseStamped", cdr.pose_stamped("world"),
                  _rows(lambda w, i=i: {"position": w["pos"][:, i], "orientation": w.xyzw()[:, i]}), "row"),
            Topic(f"/{a}/odom", "nav_msgs/Odometry", cdr.odometry("world", a),
                  _rows(lambda w, i=i: {"position": w["pos"][:, i], "orientation": w.xyzw()[:, i],
                                        "linear": w.body_vel()[:, i], "angular": w["omega"][:, i]}), "row"),
            Topic(f"/{a}/wrench", "geometry_msgs/WrenchStamped", cdr.wrench_stamped(a),
                  _rows(lambda w, i=i: {"force": _force(w["thrust"][:, i]), "torque": w["torque"][:, i]}), "row"),
            Topic(f"/{a}/reference", "geometry_msgs/PointStamped", cdr.point_stamped("world"),
                  _rows(lambda w, i=i: {"point": w["ref_pos"][:, i]}), "row"),
        ]
        for label, (group, state) in MARGIN_GROUPS.items():
            if {f"lo_{group}", f"hi_{group}", state} <= keys:
                topics.append(Topic(f"/{a}/margin/{label}", "geometry_msgs/Vector3Stamped", cdr.vector3_stamped(a),
                                    _rows(lambda w, i=i, g=group, s=state: {"vector": w.margin(g, s)[:, i]}), "row"))
        if "rotor_thrust" in keys:
            topics.append(Topic(f"/{a}/rotors", "std_msgs/Float64MultiArray",
                                cdr.float64_multi_array("rotor_thrust_N", 4),
                                _rows(lambda w, i=i: {"data": w["rotor_thrust"][:, i]}), "row"))
        for loop in info.loops:
            if {f"delivered_{loop}", f"dropped_{loop}"} <= keys:
                topics.append(Topic(f"/{a}/command_link/{loop}", "std_msgs/Float64MultiArray",
                                    cdr.float64_multi_array("delivered,dropped_total", 2),
                                    _rows(lambda w, i=i, lp=loop: {"data": _stack(
                                        w[f"delivered_{lp}"][:, i], w[f"dropped_{lp}"][:, i])}), "row"))
    if info.link_to is not None and set(LINK_FIELDS) <= keys:
        for e, (j, i) in enumerate(zip(info.link_from, info.link_to)):
            topics.append(Topic(f"/{names[i]}/network/from_{names[j]}", "std_msgs/Float64MultiArray",
                                cdr.float64_multi_array("sent,delivered,dropped,age_s,live", len(LINK_FIELDS)),
                                _rows(lambda w, e=e: {"data": _stack(*(w[f][:, e] for f in LINK_FIELDS))}), "row"))
    for i, a in enumerate(names):
        for loop in info.loops:
            if f"transmit_{loop}" in keys:
                topics.append(Topic(f"/{a}/transmit/{loop}", "std_msgs/UInt64", cdr.uint64(),
                                    _transmissions(f"transmit_{loop}", i), "event"))
    return topics


def _clock(info: RunInfo) -> Callable[[Window], Messages]:
    every = info.control_every

    def messages(win: Window) -> Messages:
        first = -(-win.k0 // every) * every
        return np.arange(first, win.k1, every, dtype=np.int64), {}

    return messages


def _transmissions(key: str, i: int) -> Callable[[Window], Messages]:
    """One message at every step agent ``i``'s loop transmitted; ``data`` counts them from 1."""
    sent = [0]

    def messages(win: Window) -> Messages:
        k = np.flatnonzero(win[key][:, i]).astype(np.int64) + win.k0
        data = np.arange(sent[0] + 1, sent[0] + 1 + len(k), dtype=np.uint64)
        sent[0] += len(k)
        return k, {"data": data}

    return messages
