"""The lifecycle both compiled baselines (PID, SE(3)) share around their kernel: construction from
a formation, ``reset``'s checks of h, t, the period, the airframe and the observation, and the
start of a run (state cleared, first call flagged). The laws stay in each baseline's kernel, the
shared trigger in ``triggers``."""

from __future__ import annotations

import math
from numbers import Real

import numpy as np

from quavmj.controllers.baselines.formation_input import FormationArrays, formation_arrays
from quavmj.controllers.baselines.kernel_step import KernelStep
from quavmj.controllers.interface import Airframe, Formation, Observation

__all__ = ["BaselineController"]


def _obs_shapes(n: int) -> dict[str, tuple[int, ...]]:
    """The observation's fields and their shapes for ``n`` agents (:data:`_OPTIONAL` may be None)."""
    return {"pos": (n, 3), "vel": (n, 3), "euler": (n, 3), "omega": (n, 3), "leader_pos": (3,),
            "leader_vel": (3,), "quat": (n, 4), "R": (n, 3, 3), "leader_acc": (3,)}


_OPTIONAL = ("quat", "R", "leader_acc")


class BaselineController(KernelStep):
    """The lifecycle of a compiled baseline (protocol v2): the subclass sets ``name`` (the prefix of
    every error), ``Params``, ``kernel``, ``State`` (a NamedTuple with ``zeros(n)``, ``counts`` and
    ``first``) and the layout; calls :meth:`_build` from ``__init__`` and, in ``reset``,
    :meth:`_check_step`, :meth:`_check_airframe`, :meth:`_check_obs`, then :meth:`_start` with its
    record. Both loops' transmissions go over the link as ``loop_outputs``."""

    name: str
    Params: type
    State: type
    loops = ("p", "att")
    loop_outputs = {"p": ("thrust",), "att": ("torque",)}  # what a transmission carries over a radio link

    def _build(self, params, formation: Formation | None, kernel, layout: dict[str, slice],
               n_signals: int) -> FormationArrays:
        """Check ``params`` and the formation; allocate the signals, the transmissions, the state
        and the fallbacks of ``KernelStep.step``. Returns the formation's arrays."""
        self.params = params if params is not None else self.Params()
        if not isinstance(self.params, self.Params):
            raise ValueError(f"{self.name}.params: expected {self.Params.__name__}, got {type(self.params).__name__}")
        fa = formation_arrays(self.name, formation, float(self.params.consensus))
        n = fa.offsets.shape[0]
        self._offsets, self._indptr, self._indices, self._weights = fa.offsets, fa.indptr, fa.indices, fa.weights
        self.formation = formation
        self.n = n
        self.period = None if self.params.period is None else float(self.params.period)
        self.signals = np.zeros((n, n_signals))
        self.signal_layout = dict(layout)
        self.transmitted = np.zeros((n, len(self.loops)))
        self.kernel = kernel
        self.kernel_args: tuple = ()
        self._state = self.State.zeros(n)
        self._R = np.zeros((n, 3, 3))
        self._quat = np.zeros((n, 4))
        self._acc0 = np.zeros(3)
        return fa

    def _check_step(self, t: float, h: float) -> float:
        """Check the start time ``t`` and the physics step ``h`` (the period a multiple of it);
        returns the controller period T (``period``, or h)."""
        if isinstance(h, bool) or not isinstance(h, Real) or not (math.isfinite(h) and h > 0):
            raise ValueError(f"{self.name}.h: physics step must be a finite number > 0, got {h!r}")
        if isinstance(t, bool) or not (isinstance(t, Real) and math.isfinite(t)):
            raise ValueError(f"{self.name}.t: must be a finite number, got {t!r}")
        if self.period is None:
            return float(h)
        r = self.period / h
        if round(r) < 1 or abs(r - round(r)) > 1e-9 * max(1.0, r):
            raise ValueError(f"{self.name}.period: must be a multiple of the physics step h = {h!r} s, "
                             f"got {self.period!r}")
        return self.period

    def _check_airframe(self, af: Airframe, fields: tuple[str, ...]) -> tuple:
        """The airframe's ``fields`` (of mass, inertia, thrust_max, torque_max) as writable C arrays,
        each finite and > 0 for every agent, then the gravity g > 0."""
        n = self.n
        if not isinstance(af, Airframe):
            raise ValueError(f"{self.name}.airframe: expected an interface.Airframe, got {type(af).__name__}")
        g = af.gravity
        if isinstance(g, bool) or not isinstance(g, Real) or not (math.isfinite(g) and g > 0):
            raise ValueError(f"{self.name}.airframe.gravity: must be a finite number > 0, got {g!r}")
        shapes = {"mass": (n,), "inertia": (n, 3), "thrust_max": (n,), "torque_max": (n, 3)}
        out = []
        for name in fields:
            a, shape = np.asarray(getattr(af, name), dtype=float), shapes[name]
            if a.shape != shape:
                raise ValueError(f"{self.name}.airframe.{name}: shape {a.shape}, expected {shape}")
            bad = ~(np.isfinite(a) & (a > 0))
            if bad.any():
                idx = tuple(np.argwhere(bad)[0].tolist())
                raise ValueError(f"{self.name}.airframe.{name}: agent {idx[0]}: must be finite and > 0, "
                                 f"got {float(a[idx])!r}")
            out.append(np.array(a, order="C"))  # writable, whatever the caller's: one compiled signature
        return (*out, float(g))

    def _check_obs(self, obs: Observation) -> dict[str, np.ndarray | None]:
        """Shapes and finiteness of the observation's fields; float64 C copies by name (None for an
        absent quat, R or leader_acc)."""
        out: dict[str, np.ndarray | None] = {}
        for name, shape in _obs_shapes(self.n).items():
            raw = getattr(obs, name)
            if raw is None and name in _OPTIONAL:
                out[name] = None
                continue
            a = np.array(raw, dtype=np.float64, order="C")
            if a.shape != shape:
                raise ValueError(f"{self.name}.observation.{name}: shape {a.shape}, expected {shape}")
            if not np.all(np.isfinite(a)):
                idx = tuple(np.argwhere(~np.isfinite(a))[0].tolist())
                who = f"agent {idx[0]}" if len(shape) > 1 else f"component {idx[0]}"
                raise ValueError(f"{self.name}.observation.{name}: {who}: non-finite value {float(a[idx])!r}")
            out[name] = a
        return out

    def _start(self, record) -> None:
        """Begin a run with ``record``: state, signals and transmissions cleared, the next call the
        first (it transmits on both loops)."""
        for a in self._state:
            a[...] = 0
        self._state.first[0] = 1
        self.signals[...] = 0.0
        self.transmitted[...] = 0.0
        self.kernel_args = (record, self._state)
