"""The environments' observation and action layouts: which numbers, in which order, within which bounds.

Both spaces are per agent and float64 (so that a policy reproducing a controller's commands reproduces
its run, ``tests/envs/test_envs.py``); arrays are agent-axis first. The gymnasium and PettingZoo environments build their ``Box`` spaces from :func:`observation_bounds`
and :class:`ActionMap`.

Observation of agent i (``D = 26 + 6 (N − 1)`` numbers), all in the world frame unless said:

====================  ====  ==================================================================  =====================
block                 size  what                                                                bound (±)
====================  ====  ==================================================================  =====================
``pos_err``           3     p_i − (y₀ + χ_i): position error from its formation reference [m]   ``safety.max_distance``
``vel_err``           3     v_i − ẏ₀ [m/s]                                                      max_speed + max|ẏ₀|
``quat``              4     attitude (w, x, y, z)                                               1
``omega``             3     body rates [rad/s], body frame                                      ``safety.max_rate``
``leader_rel``        3     y₀ − p_i [m]                                                        max_distance + max|χ|
``leader_vel``        3     ẏ₀ [m/s]                                                            max|ẏ₀| over the run
``leader_acc``        3     ÿ₀ [m/s²]                                                           max|ÿ₀| over the run
``neighbours``        6(N−1) per other agent j in index order: (p_j − p_i) − (χ_j − χ_i) [m],   2 max_distance,
                            then v_j − v_i [m/s]                                                2 max_speed
``margins``           4     per constraint group (position, velocity, attitude, rate): the      max_distance,
                            least margin over the axes, min(hi − x, x − lo); < 0 is a violation max_speed, π, max_rate
====================  ====  ==================================================================  =====================

The state is what the controller would observe (``obs_*``: the sensors' measurements with ``[sensors]``,
else the exact state). The neighbours' states are exact without ``network.enabled``; with it they are
what agent i last received over the network (``[network.neighbours]``: latency, loss, range) from
each of its in-neighbours in the scenario's graph, and 0 for the agents it does not listen to (its
graph has no edge from them) — as the paper's controller sees them. Inside the plausibility envelope every number is within its bound except the margins,
which are clipped to theirs; the last observation of a diverged episode is clipped to the space
(non-finite numbers become 0) so that every observation is in the space.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BLOCKS", "obs_size", "observation_bounds", "others_index", "Received", "received_view", "Observer",
           "ActionMap", "check_action"]

#: The blocks of an agent's observation, in order, with their sizes (n: agents).
BLOCKS = (("pos_err", 3), ("vel_err", 3), ("quat", 4), ("omega", 3), ("leader_rel", 3), ("leader_vel", 3),
          ("leader_acc", 3), ("neighbours", None), ("margins", 4))


def obs_size(n: int) -> int:
    """Length of one agent's observation: 26 of its own blocks plus 6 per other agent (relative position and
    velocity errors, :data:`BLOCKS`)."""
    return 26 + 6 * (n - 1)


def _margin_scale(safety) -> np.ndarray:
    return np.array([safety.max_distance, safety.max_speed, np.pi, safety.max_rate])


def observation_bounds(n: int, safety, offsets: np.ndarray, leader_vel: np.ndarray,
                       leader_acc: np.ndarray) -> np.ndarray:
    """``high (N, D)`` of the observation space (``low = -high``), from the run's envelope and leader."""
    vmax = float(np.abs(leader_vel).max()) + 1.0
    amax = float(np.abs(leader_acc).max()) + 1.0
    chi = float(np.abs(offsets).max())
    row = np.concatenate([
        np.full(3, safety.max_distance), np.full(3, safety.max_speed + vmax), np.ones(4), np.full(3, safety.max_rate),
        np.full(3, safety.max_distance + chi), np.full(3, vmax), np.full(3, amax),
        np.tile(np.r_[np.full(3, 2 * safety.max_distance), np.full(3, 2 * safety.max_speed)], n - 1),
        _margin_scale(safety),
    ])
    return np.tile(row, (n, 1))


def others_index(n: int) -> np.ndarray:
    """``(N, N-1)``: row i lists every agent but i, in index order (the ``neighbours`` block's order)."""
    return np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=np.int64).reshape(n, n - 1)


@dataclass(frozen=True)
class Received:
    """Where each in-edge's received state goes in the ``neighbours`` block (:func:`received_view`)."""

    receiver: np.ndarray  # (E,) agent i of edge e
    slot: np.ndarray  # (E,) position of the sender j among agent i's others (j, or j - 1 above i)
    sender: np.ndarray  # (E,) agent j
    pos: np.ndarray  # (E, 3) the neighbour channel's arrays (the network stage writes them in place)
    vel: np.ndarray


def received_view(indptr: np.ndarray, indices: np.ndarray, pos: np.ndarray, vel: np.ndarray) -> Received:
    """The block's layout of a neighbour channel's in-edges (computed once per episode)."""
    receiver = np.repeat(np.arange(indptr.size - 1), np.diff(indptr))
    slot = indices - (indices > receiver)
    return Received(receiver, slot, np.asarray(indices), pos, vel)


class Observer:
    """Every agent's observation ``(N, D)`` and its physical parts, built in preallocated arrays.

    The environment's per-step path: a handful of array operations written into buffers made once
    per episode, whatever N (no loop over agents); each call returns a fresh copy of the observation
    (a policy or replay buffer may keep it), clipped, and ``parts`` (``pos_err``, ``vel_err``,
    ``margins``): views of the unclipped buffer, valid until the next call.

    Args:
        offsets: the formation offsets χ ``(N, 3)``.
        high: the observation space's bound ``(N, D)`` (:func:`observation_bounds`); the observation
            is clipped to ``±high``.
        others: :func:`others_index`.
        received: the network's neighbour states (:func:`received_view`); None: exact neighbours.
    """

    def __init__(self, offsets: np.ndarray, high: np.ndarray, others: np.ndarray,
                 received: Received | None = None) -> None:
        n = offsets.shape[0]
        self.offsets, self.others, self.received = np.asarray(offsets, float), others, received
        self.high, self.low = high, -high
        self._obs = np.zeros((n, obs_size(n)))
        o, m = self._obs, 6 * (n - 1)
        self._blocks = {"pos_err": o[:, 0:3], "vel_err": o[:, 3:6], "quat": o[:, 6:10], "omega": o[:, 10:13],
                        "leader_rel": o[:, 13:16], "leader_vel": o[:, 16:19], "leader_acc": o[:, 19:22],
                        "neighbours": o[:, 22:22 + m].reshape(n, n - 1, 6), "margins": o[:, 22 + m:]}
        self._states = np.empty((n, 4, 3))  # p1, p2, att1, att2 of every agent
        self._above, self._below = np.empty((n, 4, 3)), np.empty((n, 4, 3))
        self._gathered = np.empty((n, n - 1, 3))
        if received is not None:  # χ_j − χ_i of each in-edge, once
            self._edge_offset = self.offsets[received.sender] - self.offsets[received.receiver]
            self._edge = np.empty((received.receiver.size, 3))

    def __call__(self, pos, vel, quat, euler, omega, leader_pos, leader_vel, leader_acc, lo: np.ndarray,
                 hi: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The observation of the observed state ``pos``… (``(N, 3)``/``(N, 4)``) and the leader's.

        ``lo``, ``hi``: ``(N, 4, 3)`` this step's absolute constraint bounds of the groups p1, p2,
        att1, att2 (as ``StateConstraints.evaluate`` gives them, stacked).
        """
        b = self._blocks
        pe = b["pos_err"]
        np.subtract(pos, leader_pos, out=pe)
        pe -= self.offsets  # p_i − (y₀ + χ_i)
        np.subtract(vel, leader_vel, out=b["vel_err"])
        b["quat"][...] = quat
        b["omega"][...] = omega
        np.subtract(leader_pos, pos, out=b["leader_rel"])
        b["leader_vel"][...] = leader_vel
        b["leader_acc"][...] = leader_acc
        x = self._states
        x[:, 0], x[:, 1], x[:, 2], x[:, 3] = pos, vel, euler, omega
        np.subtract(hi, x, out=self._above)
        np.subtract(x, lo, out=self._below)
        np.minimum(self._above, self._below, out=self._above)
        self._above.min(axis=2, out=b["margins"])  # the least margin over the axes, per group
        nb, r = b["neighbours"], self.received
        if r is None:  # (p_j − p_i) − (χ_j − χ_i) = e_j − e_i, and v_j − v_i, for every other j
            np.take(pe, self.others, axis=0, out=self._gathered)
            np.subtract(self._gathered, pe[:, None, :], out=nb[:, :, :3])
            np.take(vel, self.others, axis=0, out=self._gathered)
            np.subtract(self._gathered, vel[:, None, :], out=nb[:, :, 3:])
        else:  # (p̂_j − p_i) − (χ_j − χ_i) and v̂_j − v_i on the in-edges, 0 elsewhere (never written)
            i, e = r.receiver, self._edge
            np.subtract(r.pos, pos[i], out=e)
            e -= self._edge_offset
            nb[i, r.slot, :3] = e
            np.subtract(r.vel, vel[i], out=e)
            nb[i, r.slot, 3:] = e
        obs = self._obs.copy()
        if not np.isfinite(obs).all():  # a diverged state's last observation
            np.nan_to_num(obs, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
        np.clip(obs, self.low, self.high, out=obs)
        return obs, {"pos_err": pe, "vel_err": b["vel_err"], "margins": b["margins"]}


@dataclass(frozen=True)
class ActionMap:
    """Per agent, four numbers to the airframe's commands.

    ``"wrench"``: collective thrust on [0, thrust_max] and body torques on [−torque_max, torque_max];
    ``"rotors"``: the four rotor thrusts, each on [0, f_max]. ``units = "normalised"`` (the default)
    maps [−1, 1] linearly onto those ranges, ``x = mid + a · half`` (exact for the torques, ``mid = 0``);
    ``units = "physical"`` takes newtons and newton-metres within them as they are (a controller used
    as a policy then reproduces its run bit for bit). An action outside the space is clipped to it
    (and counted in ``info["clipped_actions"]``); a non-finite one is an error naming the agent.
    """

    kind: str  # "wrench" or "rotors"
    units: str  # "normalised" or "physical"
    mid: np.ndarray  # (N, 4)
    half: np.ndarray  # (N, 4)

    @classmethod
    def for_airframe(cls, kind: str, units: str, thrust_max: np.ndarray, torque_max: np.ndarray,
                     f_max: float | None) -> ActionMap:
        """The map for an airframe: ``"rotors"`` around half of ``f_max``, ``"wrench"`` around half thrust
        and zero torque."""
        n = thrust_max.shape[0]
        if kind == "rotors":
            mid = np.full((n, 4), 0.5 * float(f_max))
            return cls(kind, units, mid, mid.copy())
        half = np.concatenate([0.5 * thrust_max[:, None], torque_max], axis=1)
        mid = np.concatenate([0.5 * thrust_max[:, None], np.zeros((n, 3))], axis=1)
        return cls(kind, units, mid, half)

    @property
    def low(self) -> np.ndarray:
        """The action space's lower bound ``(N, 4)``: −1, or the commands' lower limits in physical units."""
        return -np.ones_like(self.mid) if self.units == "normalised" else self.mid - self.half

    @property
    def high(self) -> np.ndarray:
        """The action space's upper bound ``(N, 4)``: +1, or the commands' upper limits in physical units."""
        return np.ones_like(self.mid) if self.units == "normalised" else self.mid + self.half

    def physical(self, action: np.ndarray) -> np.ndarray:
        """``(N, 4)`` newtons / newton-metres of an action within the space."""
        return self.mid + action * self.half if self.units == "normalised" else action

    def normalise(self, command: np.ndarray) -> np.ndarray:
        """The action ``(N, 4)`` that commands ``command`` (thrust and torques, or rotor thrusts): the
        inverse of :meth:`physical`, for a controller used as a policy."""
        return (command - self.mid) / self.half if self.units == "normalised" else np.array(command, dtype=float)


def check_action(action, n: int) -> np.ndarray:
    """The action as a float64 ``(N, 4)`` array; ValueError naming the first agent with a non-finite value."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (n, 4):
        raise ValueError(f"action: expected shape ({n}, 4) (agents, [thrust, torque x, y, z] or 4 rotors), "
                         f"got {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.argwhere(bad)[0, 0])
        raise ValueError(f"action: agent {i}: non-finite value {a[i].tolist()}")
    return a
