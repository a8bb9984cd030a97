"""The scenario's ``[sensors]`` and ``[network]`` tables: what the controller measures and how
agents talk (issue 16). Both are off by default, and off means absent from the step: the paper
run is bit for bit what it was.

* ``[sensors]``: per agent a motion-capture-like source of position, velocity and attitude
  (white noise, a latency, a sample rate) and an IMU for the body rates (white noise density,
  bias random walk, a sample rate); the controller is given the last sample (held between).
* ``[network]``: the neighbour-state channel (every agent broadcasts its measured position and
  velocity; an in-neighbour's controller uses the last value it received) and the command channel
  (``command_link = "radio"``: each transmission of a controller loop is a packet to the agent's
  actuator, which holds the last command it received; ``"onboard"``, the default, is ideal).
  Each channel's links share one :class:`LinkSpec`: latency (fixed + jitter), loss (Bernoulli or
  Gilbert–Elliott), range (hard disk or log-distance path loss as gz-sim ``RFComms``) and
  capacity. The kernels are in :mod:`quavmj.network.links`; their equations and sources there.

Rates must divide the physics rate (checked against ``physics.timestep`` by :func:`check_rates`,
which the scenario calls); latencies are rounded to whole physics steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from quavmj.config.schema import ConfigError, Needs, key, table

__all__ = ["Mocap", "Imu", "Sensors", "LossSpec", "RangeSpec", "LinkSpec", "Network", "check_rates",
           "steps_of", "every_of", "JITTER_DISTRIBUTIONS"]

#: The named jitter distributions (quavmj.network.links.JITTER_*), scale = ``jitter`` [s].
JITTER_DISTRIBUTIONS = ("none", "uniform", "exponential", "halfnormal")


def _nonneg(obj, names: tuple[str, ...], unit: str) -> None:
    for name in names:
        v = getattr(obj, name)
        if not v >= 0:
            raise ConfigError(name, f"must be >= 0{' ' + unit if unit else ''}, got {v}")


def _probability(obj, names: tuple[str, ...]) -> None:
    for name in names:
        v = getattr(obj, name)
        if not 0.0 <= v <= 1.0:
            raise ConfigError(name, f"must lie in [0, 1], got {v}")


def _rate(obj, name: str = "rate") -> None:
    v = getattr(obj, name)
    if not v > 0:
        raise ConfigError(name, f"must be > 0 Hz, got {v}")


# --------------------------------------------------------------------------------------------
# Sensors


@dataclass(frozen=True)
class Mocap:
    """Position, velocity and attitude as a motion-capture system gives them.

    Every ``1/rate`` s a sample of the true state of ``latency`` s ago is taken with white noise
    added: ``p + N(0, sigma_pos² I)`` [m], ``v + N(0, sigma_vel² I)`` [m/s] (a mocap system's own
    velocity estimate), and the attitude turned by a body-frame rotation vector
    ``N(0, sigma_att² I)`` [rad] (quaternion, R and ZYX Euler angles stay consistent).
    """

    sigma_pos: float = key(0.0, unit="m", doc="white noise on the measured position")
    sigma_vel: float = key(0.0, unit="m/s", doc="white noise on the measured velocity")
    sigma_att: float = key(0.0, unit="rad", doc="white noise on the measured attitude, per body axis (a rotation vector)")
    latency: float = key(0.0, unit="s", doc="age of a mocap sample when the controller gets it (whole physics steps)")
    rate: float = key(1000.0, unit="Hz", doc="mocap sample rate (must divide the physics rate), held between samples")

    def __post_init__(self):
        for name, unit in (("sigma_pos", "m"), ("sigma_vel", "m/s"), ("sigma_att", "rad"), ("latency", "s")):
            _nonneg(self, (name,), unit)
        _rate(self)


@dataclass(frozen=True)
class Imu:
    """Body rates as a gyroscope gives them (the Kalibr / Allan-variance model): at each sample,
    ``ω + b + σ_g √rate · n`` with ``b ← b + σ_b / √rate · n'`` (n, n' standard normal), where
    ``noise_density`` σ_g [rad/s/√Hz] and ``bias_walk`` σ_b [rad/s²/√Hz]; ``bias_init`` b(0) [rad/s]."""

    noise_density: float = key(0.0, unit="rad/s/sqrt(Hz)", doc="gyro white-noise density sigma_g")
    bias_walk: float = key(0.0, unit="rad/s^2/sqrt(Hz)", doc="gyro bias random walk sigma_b")
    bias_init: float = key(0.0, unit="rad/s", doc="gyro bias at t = 0, on every axis")
    rate: float = key(1000.0, unit="Hz", doc="gyro sample rate (must divide the physics rate), held between samples")

    def __post_init__(self):
        _nonneg(self, ("noise_density",), "rad/s/sqrt(Hz)")
        _nonneg(self, ("bias_walk",), "rad/s^2/sqrt(Hz)")
        _rate(self)


@dataclass(frozen=True)
class Sensors:
    """``enabled = false`` (the default): the controller is given the exact state."""

    enabled: bool = key(False, doc="the controller is given measurements instead of the true state")
    mocap: Mocap = table(Mocap, needs=Needs("enabled", (True,), warn=True))
    imu: Imu = table(Imu, needs=Needs("enabled", (True,), warn=True))


# --------------------------------------------------------------------------------------------
# Network


@dataclass(frozen=True)
class LossSpec:
    """Packet loss of a link, drawn per packet.

    ``"bernoulli"``: each packet lost with probability ``p``. ``"gilbert_elliott"``: a two-state
    Markov chain per link, stepped once per packet (good → bad with ``p_gb``, bad → good with
    ``p_bg``), losing with ``loss_good`` / ``loss_bad`` in each state; with the defaults
    (0 and 1) the mean loss burst is ``1/p_bg`` packets and the loss rate
    ``p_gb / (p_gb + p_bg)`` (Gilbert 1960, Elliott 1963).
    """

    kind: Literal["none", "bernoulli", "gilbert_elliott"] = key("none", doc="packet loss model of every link of the channel")
    p: float = key(0.0, doc="bernoulli: probability that a packet is lost", needs=Needs("kind", ("bernoulli",)))
    p_gb: float = key(0.0, doc="gilbert_elliott: probability per packet of going from the good to the bad state",
                      needs=Needs("kind", ("gilbert_elliott",)))
    p_bg: float = key(1.0, doc="gilbert_elliott: probability per packet of going from the bad to the good state",
                      needs=Needs("kind", ("gilbert_elliott",)))
    loss_good: float = key(0.0, doc="gilbert_elliott: loss probability in the good state", needs=Needs("kind", ("gilbert_elliott",)))
    loss_bad: float = key(1.0, doc="gilbert_elliott: loss probability in the bad state", needs=Needs("kind", ("gilbert_elliott",)))

    def __post_init__(self):
        _probability(self, ("p", "p_gb", "p_bg", "loss_good", "loss_bad"))
        if self.kind == "gilbert_elliott" and self.p_bg == 0 and self.p_gb > 0:
            raise ConfigError("p_bg", "is 0: the Gilbert-Elliott channel never leaves the bad state")


@dataclass(frozen=True)
class RangeSpec:
    """Range of a link from the distance d between the two agents (true positions).

    ``"none"``: no limit. ``"disk"``: delivered only when d <= ``max_range`` [m]. ``"pathloss"``
    (gz-sim ``RFComms``): beyond ``max_range`` nothing; within it, per packet the path loss
    ``PL = l0 + 10 n log10(d / 1 m) + N(0, sigma_db²)`` [dB], the received power
    ``P = tx_power − PL`` [dBm], the QPSK bit error ``BER = erfc(sqrt(P / N0))`` with the powers
    in mW and N0 the ``noise_floor``, and the packet lost with ``1 − (1 − BER)^(8 packet_bytes)``.
    A link beyond ``max_range`` is gone from the consensus graph until it is back in range.
    """

    kind: Literal["none", "disk", "pathloss"] = key("none", doc="range model: none, disk (hard maximum) or pathloss (gz-sim RFComms)")
    max_range: float = key(50.0, unit="m", doc="no packet beyond this distance", needs=Needs("kind", ("disk", "pathloss")))
    exponent: float = key(2.5, doc="pathloss: path-loss exponent n", needs=Needs("kind", ("pathloss",)))
    l0: float = key(40.0, unit="dB", doc="pathloss: loss at 1 m", needs=Needs("kind", ("pathloss",)))
    sigma_db: float = key(10.0, unit="dB", doc="pathloss: log-normal shadowing", needs=Needs("kind", ("pathloss",)))
    tx_power: float = key(27.0, unit="dBm", doc="pathloss: transmit power", needs=Needs("kind", ("pathloss",)))
    noise_floor: float = key(-90.0, unit="dBm", doc="pathloss: receiver noise floor", needs=Needs("kind", ("pathloss",)))
    packet_bytes: int = key(64, unit="B", doc="pathloss: packet size (packet error = 1 - (1 - BER)^bits)", needs=Needs("kind", ("pathloss",)))

    def __post_init__(self):
        if not self.max_range > 0:
            raise ConfigError("max_range", f"must be > 0 m, got {self.max_range}")
        _nonneg(self, ("exponent", "sigma_db"), "")
        if self.packet_bytes < 1:
            raise ConfigError("packet_bytes", f"must be >= 1, got {self.packet_bytes}")


@dataclass(frozen=True)
class LinkSpec:
    """One channel's links: each packet is delayed by ``latency + J`` [s] (J >= 0 from
    ``jitter_dist`` with scale ``jitter``: ``"uniform"`` U[0, jitter], ``"exponential"`` mean
    jitter, ``"halfnormal"`` |N(0, jitter²)|; draws are capped at 10 jitter), rounded to whole
    physics steps. Packets can overtake each other; a receiver keeps a packet only when it is newer
    than the one it holds (an older one arriving late is counted ``stale`` and discarded), so what
    it uses is always in send order.

    ``capacity`` [packets/s]: per sender (``capacity_shared = false``) or for the whole channel
    (``true``, senders served in agent order within a step); a packet beyond it is dropped at the
    sender (``dropped_capacity``), never queued. ``None``: unlimited.
    """

    latency: float = key(0.0, unit="s", doc="fixed delay of every packet (whole physics steps)")
    jitter: float = key(0.0, unit="s", doc="scale of the extra delay J >= 0 drawn per packet",
                        needs=Needs("jitter_dist", ("uniform", "exponential", "halfnormal")))
    jitter_dist: Literal["none", "uniform", "exponential", "halfnormal"] = key(
        "none", doc="distribution of J: uniform U[0, jitter], exponential (mean jitter), halfnormal |N(0, jitter^2)|",
        needs=Needs("jitter"))
    loss: LossSpec = field(default_factory=LossSpec)
    range: RangeSpec = field(default_factory=RangeSpec)
    capacity: float | None = key(None, unit="packets/s", shown="unlimited",
                                 doc="packets a sender (or the channel) may send per second; the excess is dropped")
    capacity_shared: bool = key(False, doc="capacity is for the whole channel rather than per sender",
                                needs=Needs("capacity"))

    def __post_init__(self):
        _nonneg(self, ("latency", "jitter"), "s")
        if self.capacity is not None and not self.capacity > 0:
            raise ConfigError("capacity", f"must be > 0 packets/s (or left out: unlimited), got {self.capacity}")


@dataclass(frozen=True)
class CommandLinkSpec(LinkSpec):
    """The command channel's links (``command_link = "radio"``), with what travels on them:
    ``mode = "event"`` (the default): a packet per transmission of a controller loop, so a lost one
    is gone until that loop's next trigger; ``"stream"``: every loop's latest command is sent at every
    control period whether or not it triggered (a Crazyflie-style setpoint stream), so a loss leaves
    the previous command in force one period longer."""

    mode: Literal["event", "stream"] = key("event", doc="event: a packet per loop transmission; stream: the "
                                           "latest command re-sent every control period")


@dataclass(frozen=True)
class Network:
    """``enabled``: neighbour states go through the network (``neighbours`` links, every agent
    broadcasting at ``neighbour_rate``). ``command_link = "radio"``: commands go through the
    ``commands`` links; ``"onboard"`` (the default): the controller runs on the quad, ideal."""

    enabled: bool = key(False, doc="neighbour states travel over the network.neighbours links")
    neighbour_rate: float = key(1000.0, unit="Hz", doc="broadcast rate of each agent's state (must divide the physics rate)",
                                needs=Needs("enabled", (True,), warn=True))
    neighbours: LinkSpec = table(LinkSpec, needs=Needs("enabled", (True,), warn=True))
    command_link: Literal["onboard", "radio"] = key(
        "onboard", doc="onboard: commands reach the actuator at once; radio: over the network.commands links")
    commands: CommandLinkSpec = table(CommandLinkSpec, needs=Needs("command_link", ("radio",), warn=True))

    def __post_init__(self):
        _rate(self, "neighbour_rate")
        if self.commands.range.kind != "none":  # the controller's end of a command link has no position
            raise ConfigError("commands.range.kind", "the command channel has no range model (only latency, loss "
                              "and capacity): leave it \"none\"")


def check_rates(sensors: Sensors, network: Network, timestep: float) -> None:
    """Every sample rate must divide the physics rate 1/timestep (ConfigError naming the key)."""
    checks = (("sensors.mocap.rate", sensors.mocap.rate), ("sensors.imu.rate", sensors.imu.rate),
              ("network.neighbour_rate", network.neighbour_rate))
    for path, rate in checks:  # checked whether or not the section is enabled: the file is wrong either way
        ratio = 1.0 / (rate * timestep)
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
            raise ConfigError(path, f"{rate} Hz does not divide the physics rate {1.0 / timestep:g} Hz")


def steps_of(seconds: float, timestep: float) -> int:
    """A latency in whole physics steps (rounded to the nearest)."""
    return int(math.floor(seconds / timestep + 0.5))


def every_of(rate: float, timestep: float) -> int:
    """Physics steps per sample of a rate that divides the physics rate."""
    return max(1, int(round(1.0 / (rate * timestep))))

