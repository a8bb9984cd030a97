"""A controller of your own, flown by quavmj: a PD formation controller with consensus offsets.

Run it:  quavmj run paper --set controller.kind=quavmj.experiments.example_controller:PDFormation
(in your project: ``kind = "mypkg.mymodule:MyController"``). Protocol: quavmj.controllers.interface.
"""

from dataclasses import dataclass

import numpy as np


class PDFormation:
    @dataclass(frozen=True)
    class Params:  # the scenario's [controller] keys besides `kind`
        kp: float = 4.0  # 1/s², position gain (mass-normalised)
        kd: float = 3.0  # 1/s, velocity gain
        consensus: float = 0.5  # weight of the neighbours' offset errors
        k_att: float = 100.0  # 1/s², attitude gain (inertia-normalised)
        k_rate: float = 20.0  # 1/s, body-rate gain

        def __post_init__(self):
            for name in ("kp", "kd", "k_att", "k_rate"):
                if not getattr(self, name) > 0:
                    raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")

    kernel, kernel_args, loops, period = None, (), (), None

    def __init__(self, params, formation):
        self.p, self.chi, self.A = params, formation.offsets, formation.adjacency
        self.n = len(self.chi)
        self.signals, self.signal_layout = np.zeros((self.n, 3)), {"pos_err": slice(0, 3)}
        self.transmitted = np.zeros((self.n, 0))

    def reset(self, t, obs, airframe, h):
        self.m, self.J, self.g = airframe.mass[:, None], airframe.inertia, airframe.gravity

    def step(self, k, t, obs, thrust, torque):
        p = self.p
        q = obs.pos - self.chi  # every agent's estimate of the leader
        e = q - obs.leader_pos + p.consensus * (self.A.sum(1)[:, None] * q - self.A @ q)
        a = obs.leader_acc - p.kp * e - p.kd * (obs.vel - obs.leader_vel) + [0.0, 0.0, self.g]
        psi = obs.euler[:, 2]
        roll = np.arctan2(a[:, 0] * np.sin(psi) - a[:, 1] * np.cos(psi), a[:, 2])
        pitch = np.arctan2(a[:, 0] * np.cos(psi) + a[:, 1] * np.sin(psi), a[:, 2])
        thrust[:] = self.m[:, 0] * (a @ [0.0, 0.0, 1.0]) / (np.cos(obs.euler[:, 0]) * np.cos(obs.euler[:, 1]))
        err = obs.euler - np.stack([roll, pitch, np.zeros(self.n)], axis=1)
        err[:, 2] = np.angle(np.exp(1j * err[:, 2]))  # yaw wrapped
        torque[:] = self.J * (-p.k_att * err - p.k_rate * obs.omega)
        self.signals[:] = e
