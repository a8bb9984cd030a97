"""The cascaded PID baseline: :mod:`.controller` (the protocol object), :mod:`.kernel` (the compiled law),
:mod:`.params` (its gains and limits). ``from quavmj.controllers.baselines.pid import PIDController``."""

from quavmj.controllers.baselines.pid.controller import PIDController, PIDParams, pid_step

__all__ = ["PIDController", "PIDParams", "pid_step"]
