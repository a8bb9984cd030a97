"""Wind: a drag force on each quad's relative airspeed, driven by constant wind or Dryden gusts.

Wind enters eq. (1) only through ``D1``::

    v_rel = v - w(t)
    D1_drag = -(c1 * v_rel + c2 * |v_rel| v_rel) / m        (per axis, world frame)

``w(t)`` is state-independent (``wind_velocity``, vectorised over time); the drag itself depends on
the quad's velocity and is evaluated every step (:func:`drag_kernel` in the fast loop,
:meth:`DragModel.accel` elsewhere). The attitude is not affected (no drag torque is modelled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from quavmj.physics.disturbances import Disturbance, agent_array, sample_times

__all__ = ["DragModel", "ConstantWind", "DrydenWind", "drag_kernel"]

#: Default drag coefficients of a 1.4 kg, 450 mm-class quad (see DragModel).
C1_DEFAULT = (0.25, 0.25, 0.10)  # N s/m
C2_DEFAULT = (0.03, 0.03, 0.06)  # N s^2/m^2


@numba.njit(cache=True)
def drag_kernel(vel, wind, c1, c2, mass, D1) -> None:
    """``D1 += -(c1 * v_rel + c2 * |v_rel| v_rel) / m`` with ``v_rel = vel - wind``, all ``(N,3)``.

    The one drag implementation: the run's disturbance stage calls it every step, and
    :meth:`DragModel.accel` evaluates the same expression, in the same order, with numpy.
    """
    for i in range(vel.shape[0]):
        rx, ry, rz = vel[i, 0] - wind[i, 0], vel[i, 1] - wind[i, 1], vel[i, 2] - wind[i, 2]
        speed = np.sqrt(rx * rx + ry * ry + rz * rz)
        D1[i, 0] -= (c1[i, 0] * rx + c2[i, 0] * speed * rx) / mass[i]
        D1[i, 1] -= (c1[i, 1] * ry + c2[i, 1] * speed * ry) / mass[i]
        D1[i, 2] -= (c1[i, 2] * rz + c2[i, 2] * speed * rz) / mass[i]


@dataclass(frozen=True, eq=False)
class DragModel:
    """Per-agent airframe drag, ``F = -(c1 * v_rel + c2 * |v_rel| v_rel)`` [N], world axes.

    Default coefficients, for a 1.4 kg quad with a 450 mm X frame and 10" rotors:

    * ``c1 = (0.25, 0.25, 0.10)`` N s/m: rotor drag (blade flapping and induced drag), linear in the
      airspeed. Identifications of small quads report mass-normalised in-plane coefficients of about
      0.1-0.5 1/s; 0.25 N s/m is 0.18 1/s here. It is smaller along the rotor axis.
    * ``c2 = (0.03, 0.03, 0.06)`` N s^2/m^2: parasitic drag ``rho Cd A / 2`` with ``Cd ~ 1``,
      frontal area ~0.05 m^2 (frame, battery, arms) and ~0.1 m^2 seen from above.

    A 5 m/s wind then pushes with 0.25*5 + 0.03*25 = 2.0 N (1.4 m/s^2, ~8 deg of tilt to hold).

    Attributes: ``c1``, ``c2`` ``(N,3)`` >= 0; ``mass (N,)`` [kg] > 0 (pass the scene's masses).
    """

    c1: NDArray[np.float64]
    c2: NDArray[np.float64]
    mass: NDArray[np.float64]

    def __post_init__(self) -> None:
        c1 = agent_array("DragModel", "c1", self.c1, nonnegative=True)
        n = c1.shape[0]
        c2 = agent_array("DragModel", "c2", self.c2, n, nonnegative=True, broadcast=True)
        mass = np.array(self.mass, dtype=float)
        if mass.ndim == 0:
            mass = np.full(n, float(mass))
        if mass.shape != (n,):
            raise ValueError(f"DragModel.mass: expected shape ({n},), got {mass.shape}")
        if not (np.isfinite(mass) & (mass > 0)).all():
            i = int(np.argmax(~(np.isfinite(mass) & (mass > 0))))
            raise ValueError(f"DragModel.mass[{i}]: must be > 0 and finite, got {mass[i]}")
        mass.setflags(write=False)
        object.__setattr__(self, "c1", c1)
        object.__setattr__(self, "c2", c2)
        object.__setattr__(self, "mass", mass)

    @classmethod
    def default(cls, n: int, mass: ArrayLike = 1.4) -> DragModel:
        """The default quadrotor's drag (``C1_DEFAULT``, ``C2_DEFAULT`` for every agent) at ``mass`` [kg]."""
        return cls(np.tile(C1_DEFAULT, (n, 1)), np.tile(C2_DEFAULT, (n, 1)), mass)

    @property
    def n(self) -> int:
        """Number of agents N."""
        return self.c1.shape[0]

    def same_as(self, other: DragModel) -> bool:
        """Whether ``other`` has equal coefficients and masses: :class:`DisturbanceSum` accepts several wind
        terms only with one drag model."""
        return other is self or (
            np.array_equal(self.c1, other.c1)
            and np.array_equal(self.c2, other.c2)
            and np.array_equal(self.mass, other.mass)
        )

    def accel(self, vel: ArrayLike, wind: ArrayLike) -> NDArray[np.float64]:
        """Drag acceleration ``D1_drag (N,3)`` for world velocities and wind ``(N,3)``."""
        v_rel = np.asarray(vel, dtype=float) - np.asarray(wind, dtype=float)
        speed = np.linalg.norm(v_rel, axis=-1, keepdims=True)
        return -(self.c1 * v_rel + self.c2 * speed * v_rel) / self.mass[:, None]


def _resolve_drag(owner: str, drag: DragModel | None, n: int | None) -> tuple[DragModel, int]:
    if drag is None:
        if n is None:
            raise ValueError(f"{owner}: give n (or per-agent arrays, or a drag model) to fix the number of agents")
        return DragModel.default(n), n
    if not isinstance(drag, DragModel):
        raise ValueError(f"{owner}.drag: expected a DragModel, got {type(drag).__name__}")
    if n is not None and drag.n != n:
        raise ValueError(f"{owner}.drag: built for {drag.n} agents, the wind for {n}")
    return drag, drag.n


def _n_from(value: ArrayLike, n: int | None) -> int | None:
    shape = np.shape(value)
    return shape[0] if len(shape) == 2 and n is None else n


class ConstantWind(Disturbance):
    """A steady world-frame wind ``w`` [m/s], ``(3,)`` for all agents or ``(N,3)``, acting through drag."""

    def __init__(self, velocity: ArrayLike, drag: DragModel | None = None, n: int | None = None) -> None:
        n = _n_from(velocity, n)
        drag, n = _resolve_drag("ConstantWind", drag, n)
        self.velocity = agent_array("ConstantWind", "velocity", velocity, n, broadcast=True)
        super().__init__(n)
        self.drag = drag

    def wind_velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """The steady wind ``(K,N,3)`` [m/s], the same at every time."""
        t = sample_times(self.name, t)
        return np.broadcast_to(self.velocity, (t.shape[0], self.n, 3)).copy()


class DrydenWind(Disturbance):
    """Seeded turbulence: mean wind plus first-order Dryden gusts per world axis (MIL-F-8785C style).

    Each gust component is the output of the shaping filter ``sigma sqrt(2L/(pi V)) / (1 + (L/V) s)``
    driven by unit white noise: a first-order Gauss-Markov process of standard deviation ``sigma`` and
    correlation time ``L / V``. It is sampled on a fixed internal grid ``dt_gust`` with the exact
    discretisation ``g[k+1] = a g[k] + sigma sqrt(1 - a^2) xi[k]``, ``a = exp(-V dt_gust / L)``,
    started from the stationary distribution, and linearly interpolated at the requested times.
    The noise of grid block ``b`` (1024 samples) is drawn from ``default_rng([seed, b + 1])`` (the
    initial state from ``[seed, 0]``), so the gust at time ``t`` depends only on ``seed`` and ``t``:
    the same seed gives the same gusts on any time grid and in any chunking.

    Defaults: light turbulence at 10 m altitude by MIL-F-8785C's low-altitude model (W20 = 7.7 m/s):
    ``sigma_w = 0.1 W20 = 0.77``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4 = 1.46``
    m/s; ``L_w = h = 10 m``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2 = 67 m`` (h in ft in the
    formulas). The horizontal values are applied to world x and y, the vertical to z; the real model
    aligns u with the mean wind. ``shared=False`` gives each agent independent gusts; ``shared=True``
    one gust field for all (a formation a few metres wide sees nearly the same gust).

    Args:
        mean: mean wind ``(3,)`` or ``(N,3)`` [m/s].
        sigma: gust standard deviation per axis ``(3,)`` [m/s], >= 0.
        length_scale: ``L`` per axis ``(3,)`` [m], > 0.
        airspeed: ``V`` [m/s] > 0, the airspeed that sets the correlation time ``L/V``.
        seed: integer seed.
        drag: the drag model; default :meth:`DragModel.default`.
        n: number of agents when neither ``mean`` nor ``drag`` says it.
        dt_gust: internal grid step [s], > 0 (10 ms resolves correlation times down to ~0.1 s).
    """

    BLOCK = 1024

    def __init__(
        self,
        mean: ArrayLike = (0.0, 0.0, 0.0),
        sigma: ArrayLike = (1.46, 1.46, 0.77),
        length_scale: ArrayLike = (67.0, 67.0, 10.0),
        airspeed: float = 5.0,
        seed: int = 0,
        drag: DragModel | None = None,
        n: int | None = None,
        *,
        shared: bool = False,
        dt_gust: float = 0.01,
    ) -> None:
        owner = "DrydenWind"
        n = _n_from(mean, n)
        drag, n = _resolve_drag(owner, drag, n)
        self.mean = agent_array(owner, "mean", mean, n, broadcast=True)
        self.sigma = agent_array(owner, "sigma", sigma, n, nonnegative=True, broadcast=True)
        self.length_scale = agent_array(owner, "length_scale", length_scale, n, positive=True, broadcast=True)
        for name, value in (("airspeed", airspeed), ("dt_gust", dt_gust)):
            if isinstance(value, bool) or not np.isfinite(value) or value <= 0:
                raise ValueError(f"{owner}.{name}: must be > 0 and finite, got {value!r}")
        if isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ValueError(f"{owner}.seed: must be a non-negative integer, got {seed!r}")
        super().__init__(n)
        self.drag = drag
        self.airspeed = float(airspeed)
        self.seed = int(seed)
        self.shared = bool(shared)
        self.dt_gust = float(dt_gust)
        self._a = np.exp(-self.airspeed * self.dt_gust / self.length_scale)
        self._b = self.sigma * np.sqrt(1.0 - self._a**2)
        self._gust = np.empty((0, n, 3))  # cache of grid samples, extended block by block

    def _noise_shape(self) -> tuple[int, ...]:
        return (1, 3) if self.shared else (self.n, 3)

    def _extend(self, k_max: int) -> None:
        """Generate grid samples up to index ``k_max`` (inclusive), block by block."""
        done = self._gust.shape[0]
        if k_max < done:
            return
        blocks = []
        if done == 0:
            g = self.sigma * np.random.default_rng([self.seed, 0]).standard_normal(self._noise_shape())
        else:
            g = self._gust[-1]
        b = done // self.BLOCK
        while done + sum(len(x) for x in blocks) <= k_max:
            xi = np.random.default_rng([self.seed, b + 1]).standard_normal((self.BLOCK, *self._noise_shape()))
            block = np.empty((self.BLOCK, self.n, 3))
            start = 0
            if b == 0:  # sample 0 is the stationary initial state itself
                block[0] = g
                start = 1
            for k in range(start, self.BLOCK):
                g = self._a * g + self._b * xi[k - 1 if b == 0 else k]
                block[k] = g
            blocks.append(block)
            b += 1
        self._gust = np.concatenate([self._gust, *blocks])

    def gusts(self, t: ArrayLike) -> NDArray[np.float64]:
        """Gust velocity ``(K,N,3)`` at times ``t >= 0`` (the mean is not included)."""
        t = sample_times(self.name, t)
        if t.size and t.min() < 0:
            raise ValueError(f"DrydenWind: time must be >= 0, got {t.min()}")
        if t.size == 0:
            return np.zeros((0, self.n, 3))
        s = t / self.dt_gust
        k = np.floor(s).astype(np.int64)
        self._extend(int(k.max()) + 1)
        frac = (s - k)[:, None, None]
        return (1.0 - frac) * self._gust[k] + frac * self._gust[k + 1]

    def wind_velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """The mean wind plus the Dryden gusts ``(K,N,3)`` [m/s] at times ``t >= 0``."""
        return self.mean + self.gusts(t)
