"""What a run keeps and how strict it is: ``[output]`` (logging, recording, MCAP, settling time) and ``[safety]``
(the envelope that ends a diverging run, strict constraints)."""

from __future__ import annotations

from dataclasses import dataclass

from quavmj.config.schema import ConfigError, Needs, key


@dataclass(frozen=True)
class Output:
    """What is logged and written. ``log_every`` decimates the npz log (1 = every physics step);
    the summary's metrics and every transmission are taken at every step whatever it is
    (quavmj.simulation.stages.measure). ``record_every`` decimates the rerun recording's continuous
    signals further, in logged rows (trigger instants are always kept)."""

    log_every: int = key(10, doc="log every k-th physics step into timeseries.npz (metrics and transmissions: every step)")
    record: bool = key(False, doc="also write recording.rrd (rerun), as --record")
    record_every: int = key(2, doc="the recording keeps every k-th logged row of its continuous signals (trigger instants are kept)",
                            needs=Needs("record", (True,), warn=True))
    settle_s: float = key(10.0, unit="s", doc="tracking metrics are taken after it (a shorter run: its second half)")
    mcap: bool = key(False, doc="also write run.mcap (ROS 2 messages for Foxglove, PlotJuggler, rosbag tools), as --mcap")
    mcap_profile: str = key("crazyswarm2", doc="the MCAP topic names: crazyswarm2 (/cf1 ...) or px4 (/px4_1 ...)")

    def __post_init__(self):
        for name in ("log_every", "record_every"):
            if getattr(self, name) < 1:
                raise ConfigError(name, f"must be >= 1, got {getattr(self, name)}")
        if self.settle_s < 0:
            raise ConfigError("settle_s", f"must be >= 0 s, got {self.settle_s}")
        if self.mcap_profile not in ("crazyswarm2", "px4"):  # quavmj.outputs.mcap.topics.PROFILES
            raise ConfigError("mcap_profile", f"unknown topic profile {self.mcap_profile!r} (known: crazyswarm2, px4)")


@dataclass(frozen=True)
class Safety:
    """Divergence envelope: leaving it stops the run (status "diverged")."""

    max_distance: float = key(100.0, unit="m", doc="distance from the agent's reference that stops the run")
    max_speed: float = key(100.0, unit="m/s", doc="speed that stops the run")
    max_tilt: float = key(1.5, unit="rad", doc="|roll| or |pitch| that stops the run (ZYX is singular at pi/2)")
    max_rate: float = key(200.0, unit="rad/s", doc="body rate that stops the run")
    strict: bool = key(False, doc="a constraint violation is fatal (exit 4), as --strict")

    def __post_init__(self):
        for name, unit in (("max_distance", "m"), ("max_speed", "m/s"), ("max_tilt", "rad"), ("max_rate", "rad/s")):
            if not getattr(self, name) > 0:  # an envelope of zero stops every run at t = 0
                raise ConfigError(name, f"must be > 0 {unit}, got {getattr(self, name)}")


