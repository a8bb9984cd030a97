"""The controller protocol the runner drives (version 2): the paper's controller, the baselines, yours.

Per run the runner calls ``reset(t0, obs, airframe, h)`` once, then ``step(k, t_k, obs, thrust,
torque)`` every control period with preallocated outputs, and reads ``signals`` (columns named
by ``signal_layout``) and ``transmitted`` after each call. Arrays carry the agent axis first.

* ``period`` [s]: how often the controller runs; a multiple of the physics step h (the runner
  holds ``thrust`` and ``torque`` between calls, a zero-order hold). ``None`` means every step.
* ``loops``: names of the controller's transmitted loops (the paper's: ``("p", "att")``);
  ``transmitted (N, len(loops))`` is rewritten every call, 1.0 where that agent's loop sent a
  new command at this call. The runner counts transmissions from it, for any controller.
* ``kernel`` (optional): one numba-compiled function doing exactly what ``step`` does, so that
  the compiled loop calls it directly (``None``: the runner calls ``step`` from Python)::

      kernel(k, t, pos, vel, quat, R, euler, omega, leader_pos, leader_vel, leader_acc,
             thrust, torque, signals, transmitted, *kernel_args)

  with any number of ``kernel_args`` (NamedTuples of arrays, arrays, scalars). A kernel defined
  at module level of an importable module with ``cache=True`` is compiled once and cached.

Two optional attributes connect a controller to the network of a run (``[network]``, issue 16);
a controller without them works as before:

* ``loop_outputs``: ``{loop: ("thrust",) | ("torque",) | ("thrust", "torque")}``, which part of
  the command each loop's transmission carries to the actuator over the command channel
  (``network.command_link = "radio"``). Left out, every loop carries the whole command; a
  controller with no loops sends the whole command at every call.
* ``neighbour_channel``: a :class:`NeighbourChannel` of arrays the controller reads in its
  consensus. With ``network.enabled`` the runner's network stage fills them before every control
  call and sets ``on[0] = 1``: the last position and velocity received over each in-edge (i ← j,
  in the CSR order ``indptr``/``indices`` the controller gives), their age, and whether the link
  is in range. The controller must use them in place of ``pos[j]``, ``vel[j]`` when ``on[0] == 1``
  and read ``pos[j]``, ``vel[j]`` exactly as without a network when it is 0. A controller without
  it has no neighbour channel: under ``network.enabled`` it still reads every agent's exact
  observation (the SE(3) and PID baselines, which use no neighbour state, are such controllers).
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Protocol, runtime_checkable

import numpy as np

__all__ = ["Observation", "Airframe", "Formation", "NeighbourChannel", "Controller"]


class Observation(NamedTuple):
    """What a controller sees at t_k; float64, C-contiguous, agent axis first.

    pos, vel: world position [m] / velocity [m/s] ``(N, 3)``; euler: ZYX (φ, θ, ψ) [rad] ``(N, 3)``;
    omega: body-frame angular velocity [rad/s] ``(N, 3)``; leader_pos, leader_vel, leader_acc:
    y₀, ẏ₀, ÿ₀ ``(3,)``; quat: body-to-world attitude (w, x, y, z) ``(N, 4)``; R: the same as a
    rotation matrix ``(N, 3, 3)``. The last three are ``None`` only where a caller has no such
    data (a hand-built observation in a test).
    """

    pos: np.ndarray
    vel: np.ndarray
    euler: np.ndarray
    omega: np.ndarray
    leader_pos: np.ndarray
    leader_vel: np.ndarray
    quat: np.ndarray | None = None
    R: np.ndarray | None = None
    leader_acc: np.ndarray | None = None


class Airframe(NamedTuple):
    """The physical parameters of each agent, as the plant has them."""

    mass: np.ndarray  # (N,) kg
    inertia: np.ndarray  # (N,3) kg m², diagonal of J in the body frame
    thrust_max: np.ndarray  # (N,) N, collective thrust limit (the minimum is 0)
    torque_max: np.ndarray  # (N,3) N m, |τ| limit per body axis
    gravity: float  # m/s², g > 0 (gravity is −g e₃ in the z-up world)
    # A rotor airframe's mixer as plain numbers (None on the ideal airframe): [F, τ] = A f for rotor
    # thrusts f in [0, rotor_f_max] (quavmj.physics.rotors), and the rotors' first-order lag.
    allocation: np.ndarray | None = None  # (N,4,4)
    rotor_f_max: np.ndarray | None = None  # (N,) N per rotor
    tau_m: np.ndarray | None = None  # (N,) s, time constant of the actuator's first-order lag


class Formation(NamedTuple):
    """The formation a controller is built for: offsets from the leader and the leader graph."""

    offsets: np.ndarray  # (N,3) m, χ_i: agent i's reference is y₀ + χ_i
    adjacency: np.ndarray  # (N,N) a_ij > 0: agent i receives agent j's state
    pinning: np.ndarray  # (N,) b_i > 0: agent i receives the leader's state
    #: (N,) rad, the desired yaw ψ_d of each agent (the scenario's agents.yaw_d; None only where a
    #: caller builds a Formation by hand)
    yaw_d: np.ndarray | None = None


class NeighbourChannel(NamedTuple):
    """The neighbour-state channel of a controller (the protocol's optional extension, above).

    One row per in-edge e of agent i from sender j = ``indices[e]``, ``indptr[i] <= e <
    indptr[i+1]``; every array is the controller's own (the network stage writes in place)."""

    indptr: np.ndarray  # (N+1,) int64
    indices: np.ndarray  # (E,) int64, the sender j of each edge
    pos: np.ndarray  # (E,3) m, world: the last position of j that i received
    vel: np.ndarray  # (E,3) m/s, world
    age: np.ndarray  # (E,) s, now minus the time that value was sent
    live: np.ndarray  # (E,) 1.0 while the link is in range, 0.0 while it is gone from the graph
    on: np.ndarray  # (1,) int64, set to 1 by the network stage

    @classmethod
    def for_edges(cls, indptr: np.ndarray, indices: np.ndarray) -> NeighbourChannel:
        """A channel of its own for the in-edges ``(indptr, indices)``: nothing received yet, every link live."""
        indptr, indices = (np.ascontiguousarray(x, np.int64) for x in (indptr, indices))
        e = indices.size
        return cls(indptr, indices, np.zeros((e, 3)), np.zeros((e, 3)), np.zeros(e), np.ones(e), np.zeros(1, np.int64))


@runtime_checkable
class Controller(Protocol):
    """Protocol of a formation controller (see the module docstring)."""

    n: int
    period: float | None
    signals: np.ndarray  # (N, S) float64, rewritten in place every call
    signal_layout: dict[str, slice]  # name -> columns of `signals`
    loops: tuple[str, ...]
    transmitted: np.ndarray  # (N, len(loops)) float64, 1.0 = sent at this call
    kernel: Callable | None
    kernel_args: tuple
    # Optional: ``commands = "rotors"`` (only on ``airframe.model = "rotors"``): the controller
    # commands the four rotors itself. Its ``thrust`` argument (of ``step`` and of the kernel) is then
    # an ``(N, 4)`` array of rotor thrusts [N] in the airframe's rotor order (assets/airframes/*.toml),
    # clipped to ``[0, f_max]`` by the airframe; ``torque`` is unused. Default ``"wrench"``.

    def reset(self, t: float, obs: Observation, airframe: Airframe, h: float) -> None:
        """Validate the initial state and parameters against the airframe; initialise."""

    def step(self, k: int, t: float, obs: Observation, thrust: np.ndarray, torque: np.ndarray) -> None:
        """Write the commanded thrust ``(N,)`` [N] and body torque ``(N, 3)`` [N·m] in place."""
