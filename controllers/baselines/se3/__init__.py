"""The geometric SE(3) baseline (Lee, Leok & McClamroch 2010): :mod:`.controller` (the protocol object),
:mod:`.kernel` (the compiled law), :mod:`.params` (its gains). ``from quavmj.controllers.baselines.se3 import
SE3Controller``."""

from quavmj.controllers.baselines.se3.controller import SE3Controller, SE3Params, se3_step

__all__ = ["SE3Controller", "SE3Params", "se3_step"]
