"""A user's controller that forgets a protocol member (tests/cli/test_bad_input.py names it by
``module:Class``): it has ``reset`` and ``step`` but never sets ``signal_layout``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class NoLayout:
    @dataclass(frozen=True)
    class Params:
        kp: float = 4.0

    kernel, kernel_args, loops, period = None, (), (), None

    def __init__(self, params, formation):
        self.n = len(formation.offsets)
        self.signals = np.zeros((self.n, 3))
        self.transmitted = np.zeros((self.n, 0))

    def reset(self, t, obs, airframe, h):
        pass

    def step(self, k, t, obs, thrust, torque):
        thrust[:] = 0.0
