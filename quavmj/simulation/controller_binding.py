"""How the runner drives a controller through protocol v2 (``quavmj.controllers.interface``).

What a controller is given (the observation of step k, the airframe) and what the runner reads
from it (its kernel, its period as a number of physics steps, its loops and their transmission
flags), each checked once before the first step with an error naming the controller's field.
"""

from __future__ import annotations

import inspect

import numpy as np

from quavmj.config.scenario import Scenario
from quavmj.config.schema import ConfigError
from quavmj.controllers.interface import Airframe, Controller, Observation
from quavmj.simulation.buffers import StepData
from quavmj.simulation.compose import build_controller

__all__ = ["kernel_of", "observation", "airframe", "control_every", "loops", "transmitted", "commands"]


def kernel_of(ctrl: Controller):
    """The controller's compiled kernel, or None. A numba dispatcher kept as a *class* attribute
    comes back bound to the instance (dispatchers are descriptors): the function itself is meant."""
    kernel = getattr(ctrl, "kernel", None)
    if inspect.ismethod(kernel) and hasattr(kernel.__func__, "py_func"):
        kernel = kernel.__func__
    if kernel is not None and not hasattr(kernel, "py_func"):
        raise ConfigError("controller.kernel", f"must be a numba-compiled function or None, got {type(kernel).__name__}")
    return kernel


def observation(w: StepData, k: int) -> Observation:
    """What a Python-hosted controller is given at step ``k``: the observed state (measurements under
    ``[sensors]``) and the leader's reference at ``k``."""
    return Observation(w.obs_pos, w.obs_vel, w.obs_euler, w.obs_omega, w.leader_pos[k], w.leader_vel[k], w.obs_quat,
                       w.obs_R, w.leader_acc[k])


def airframe(w: StepData, sc: Scenario) -> Airframe:
    """The plant as the controller may know it; a rotor airframe adds its mixer and lag as numbers
    (the lag: the mean of the spin-up and spin-down time constants, equal in the shipped presets);
    the ideal airframe with ``airframe.command_lag`` > 0 adds that lag as ``tau_m``."""
    base = Airframe(w.mass.copy(), w.inertia.copy(), w.thrust_max.copy(), w.torque_max.copy(),
                    float(sc.physics.gravity))
    if sc.airframe.model != "rotors":  # the ideal airframe's command lag (lag_stage) is its actuator lag
        lag = float(sc.airframe.command_lag)
        return base._replace(tau_m=np.full(w.mass.shape[0], lag)) if lag > 0 else base
    rotors, n = sc.airframe.rotors(), w.mass.shape[0]
    return base._replace(allocation=np.ascontiguousarray(np.broadcast_to(rotors.A, (n, 4, 4))),
                         rotor_f_max=np.full(n, rotors.f_max),
                         tau_m=np.full(n, 0.5 * (rotors.tau_up + rotors.tau_down)))


def control_every(ctrl: Controller, h: float, steps: int) -> int:
    """Physics steps per controller call, from its ``period`` (a multiple of h, or it is rejected)."""
    period = getattr(ctrl, "period", None)
    if period is None:
        return 1
    if not (isinstance(period, (int, float)) and np.isfinite(period) and period > 0):
        raise ConfigError("controller.period", f"must be a number > 0 s, got {period!r}")
    ratio = period / h
    every = int(round(ratio))
    if every < 1 or abs(ratio - every) > 1e-9 * max(1.0, ratio):
        raise ConfigError("controller.period", f"{period} s is not a multiple of the physics step {h} s")
    return every


def scenario_control_every(sc) -> int:
    """Physics steps per call of the controller scenario ``sc`` builds (a finished run's, read back)."""
    return control_every(build_controller(sc), sc.physics.timestep, sc.steps)


def loops(ctrl: Controller) -> tuple[str, ...]:
    """The controller's loop names (protocol v2 ``loops``, empty for none), checked: distinct identifiers,
    since they name log fields (``transmit_<loop>``)."""
    loops = tuple(getattr(ctrl, "loops", ()))
    if not all(isinstance(x, str) and x.isidentifier() for x in loops) or len(set(loops)) != len(loops):
        raise ConfigError("controller.loops", f"must be distinct identifiers, got {loops!r}")
    return loops


def transmitted(ctrl: Controller, n: int, n_loops: int) -> np.ndarray:
    """The controller's ``transmitted`` flags ``(N, L)``, checked (the compiled loop reads them in place, so
    dtype, shape and layout must be exact); zeros ``(N, 0)`` for a controller without loops."""
    flags = getattr(ctrl, "transmitted", None)
    if flags is None and n_loops == 0:
        return np.zeros((n, 0))
    if not (isinstance(flags, np.ndarray) and flags.dtype == np.float64 and flags.shape == (n, n_loops)
            and flags.flags.c_contiguous):
        got = getattr(flags, "shape", type(flags).__name__)
        raise ConfigError("controller.transmitted", f"must be a C-contiguous float64 array of shape ({n}, {n_loops}) "
                          f"(agents, loops), got {got}")
    return flags


def commands(ctrl: Controller, sc: Scenario) -> str:
    """What the controller commands: ``"wrench"`` (collective thrust and body torques, the default)
    or ``"rotors"`` (the four rotor thrusts, only on a rotor airframe)."""
    kind = getattr(ctrl, "commands", "wrench")
    if kind not in ("wrench", "rotors"):
        raise ConfigError("controller.commands", f"must be 'wrench' or 'rotors', got {kind!r}")
    if kind == "rotors" and sc.airframe.model != "rotors":
        raise ConfigError("controller.commands", "'rotors' needs airframe.model = 'rotors' (the ideal airframe "
                          "has no rotors to command)")
    return kind
