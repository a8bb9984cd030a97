"""External disturbances ``D1`` (world acceleration, m/s^2) and ``D2`` (body angular acceleration,
rad/s^2) of eq. (1) (controllers/README.md §2–§3).

Every disturbance is a small, seeded, immutable-by-convention object with the protocol

* ``d(t, state) -> (D1 (N,3), D2 (N,3))``: the general per-step value, what the plant receives;
* ``d.time_series(t (K,)) -> (D1 (K,N,3), D2 (K,N,3))``: the state-independent part, vectorised over
  time (the fast loop evaluates it for chunks of steps at once);
* ``d.wind_velocity(t (K,)) -> (K,N,3)``: the world wind velocity (zero for non-wind terms) and
  ``d.drag``: the :class:`quavmj.physics.wind.DragModel` acting on the relative airspeed ``v - w``, or None;
* ``d.python_only``: True when part of it can only be evaluated per step in Python
  (:class:`CustomDisturbance`), which forces the slow loop.

so that, for every disturbance::

    d(t, state) == time_series(t) + drag.accel(state.vel, wind_velocity(t)) + python-only part

Terms compose with ``+`` into a :class:`DisturbanceSum`. The wind classes live in :mod:`quavmj.physics.wind`.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Disturbance",
    "NoDisturbance",
    "PaperSinusoids",
    "Sinusoids",
    "StrongDisturbance",
    "CustomDisturbance",
    "DisturbanceSum",
    "agent_array",
]

Pair = tuple[NDArray[np.float64], NDArray[np.float64]]

#: controllers/README.md §3 table, agents 0..3 (the paper's QUAV 1..4).
PAPER_A1 = ((0.3, 1.2, 1.3), (1.2, 1.3, 1.1), (1.2, 1.1, 1.2), (1.1, 1.3, 1.2))
PAPER_W1 = ((0.4, 0.3, 0.5), (0.1, 0.2, 0.4), (0.3, 0.3, 0.3), (0.4, 0.3, 0.5))
PAPER_A2 = ((1.1, 1.2, 1.2), (1.1, 1.1, 1.1), (1.3, 1.1, 1.2), (1.4, 1.2, 1.3))
PAPER_W2 = ((0.5, 0.1, 0.4), (0.2, 0.3, 0.1), (0.3, 0.1, 0.4), (0.5, 0.2, 0.1))


def agent_array(
    owner: str,
    name: str,
    value: ArrayLike,
    n: int | None = None,
    *,
    nonnegative: bool = False,
    positive: bool = False,
    broadcast: bool = False,
) -> NDArray[np.float64]:
    """Validate a per-agent ``(N,3)`` parameter; errors name ``owner.name[agent]``.

    With ``broadcast`` a shared ``(3,)`` value is repeated for the ``n`` agents.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{owner}.{name}: cannot be read as a float array ({exc})") from None
    if broadcast and arr.shape == (3,) and n is not None:
        arr = np.tile(arr, (n, 1))
    expected = f"({n}, 3)" if n is not None else "(N, 3)"
    if arr.ndim != 2 or arr.shape[1] != 3 or (n is not None and arr.shape[0] != n) or arr.shape[0] < 1:
        raise ValueError(f"{owner}.{name}: expected shape {expected}, got {arr.shape}")
    checks = [(~np.isfinite(arr), "must be finite")]
    if nonnegative:
        checks.append((~(arr >= 0), "must be >= 0"))
    if positive:
        checks.append((~(arr > 0), "must be > 0"))
    for bad, what in checks:
        if bad.any():
            i, k = (int(j) for j in np.argwhere(bad)[0])
            raise ValueError(f"{owner}.{name}[{i}]: {what}, got {arr[i].tolist()} (component {k})")
    arr.setflags(write=False)
    return arr


def sample_times(owner: str, t: ArrayLike) -> NDArray[np.float64]:
    """``t`` as a 1-D float array of sample times, or a ValueError naming the disturbance ``owner``."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"{owner}.time_series: t must have shape (K,), got {t.shape}")
    if not np.isfinite(t).all():
        raise ValueError(f"{owner}: time must be finite, got {t[~np.isfinite(t)][0]}")
    return t


class Disturbance:
    """Base class: zero disturbance of ``n`` agents (``n=None`` adapts to the state it is given)."""

    python_only: bool = False
    drag = None  # quavmj.physics.wind.DragModel | None

    def __init__(self, n: int | None) -> None:
        if n is not None and (isinstance(n, bool) or int(n) != n or n < 1):
            raise ValueError(f"{type(self).__name__}.n: must be an integer >= 1, got {n!r}")
        self.n = None if n is None else int(n)

    @property
    def name(self) -> str:
        """The name error messages give the disturbance: its class name (:class:`CustomDisturbance` adds
        its function's)."""
        return type(self).__name__

    # -- the protocol ---------------------------------------------------------------------------
    def time_series(self, t: ArrayLike) -> Pair:
        """The state-independent ``(D1, D2)`` at times ``t (K,)``, each ``(K,N,3)``: zero here, what a
        subclass overrides."""
        t = sample_times(self.name, t)
        shape = (t.shape[0], self._n_or_fail(), 3)
        return np.zeros(shape), np.zeros(shape)

    def wind_velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """The world wind velocity [m/s] at times ``t (K,)``, ``(K,N,3)``: zero for a term that is not wind."""
        t = sample_times(self.name, t)
        return np.zeros((t.shape[0], self._n_or_fail(), 3))

    def per_step(self, t: float, state) -> Pair | None:
        """The python-only part at ``(t, state)``; None for terms without one."""
        return None

    def __call__(self, t: float, state) -> Pair:
        """The full per-step value ``(D1, D2)`` at ``(t, state)``: time series, drag on the relative
        airspeed, python-only part (the identity of the module docstring)."""
        n = state.pos.shape[0]
        if self.n is not None and self.n != n:
            raise ValueError(f"{self.name}: built for {self.n} agents, the state has {n}")
        tt = np.array([float(t)])
        D1, D2 = self._time_series_n(tt, n)
        D1, D2 = D1[0], D2[0]
        if self.drag is not None:
            D1 += self.drag.accel(state.vel, self._wind_n(tt, n)[0])
        extra = self.per_step(float(t), state)
        if extra is not None:
            D1 += extra[0]
            D2 += extra[1]
        return D1, D2

    def __add__(self, other: Disturbance) -> DisturbanceSum:
        if not isinstance(other, Disturbance):
            return NotImplemented
        return DisturbanceSum(self, other)

    # -- helpers --------------------------------------------------------------------------------
    def _n_or_fail(self) -> int:
        if self.n is None:
            raise ValueError(f"{self.name}: number of agents unknown (give n)")
        return self.n

    def _time_series_n(self, t, n: int) -> Pair:
        if self.n is None:  # adaptive terms (CustomDisturbance): state-free part is zero
            shape = (np.shape(t)[0], n, 3)
            return np.zeros(shape), np.zeros(shape)
        return self.time_series(t)

    def _wind_n(self, t, n: int) -> NDArray[np.float64]:
        if self.n is None:
            return np.zeros((np.shape(t)[0], n, 3))
        return self.wind_velocity(t)


class NoDisturbance(Disturbance):
    """``D1 = D2 = 0`` for ``n`` agents."""

    def __init__(self, n: int) -> None:
        super().__init__(n)


class _Sinusoids(Disturbance):
    """``D1 = a1 * f1(w1 t + ph1)``, ``D2 = a2 * f2(w2 t + ph2)`` per agent and axis, ``f`` sin or cos."""

    _cos1 = False
    _cos2 = False

    def __init__(
        self,
        a1: ArrayLike,
        w1: ArrayLike,
        a2: ArrayLike,
        w2: ArrayLike,
        n: int | None = None,
        ph1: ArrayLike = 0.0,
        ph2: ArrayLike = 0.0,
    ):
        owner = type(self).__name__
        self.a1 = agent_array(owner, "a1", a1, n, broadcast=True)
        n = self.a1.shape[0]
        self.w1 = agent_array(owner, "w1", w1, n, nonnegative=True, broadcast=True)
        self.a2 = agent_array(owner, "a2", a2, n, broadcast=True)
        self.w2 = agent_array(owner, "w2", w2, n, nonnegative=True, broadcast=True)
        self.ph1 = agent_array(owner, "ph1", np.broadcast_to(np.asarray(ph1, float), (3,)) if np.ndim(ph1) == 0 else ph1, n, broadcast=True)
        self.ph2 = agent_array(owner, "ph2", np.broadcast_to(np.asarray(ph2, float), (3,)) if np.ndim(ph2) == 0 else ph2, n, broadcast=True)
        super().__init__(n)

    def time_series(self, t: ArrayLike) -> Pair:
        t = sample_times(self.name, t)[:, None, None]
        f1 = np.cos if self._cos1 else np.sin
        f2 = np.cos if self._cos2 else np.sin
        return self.a1 * f1(self.w1 * t + self.ph1), self.a2 * f2(self.w2 * t + self.ph2)


class Sinusoids(_Sinusoids):
    """General sinusoids in the paper's form, with phases (Monte-Carlo draws)::

        D1 = a1 * sin(w1 t + ph1)  [m/s^2, world]      D2 = a2 * cos(w2 t + ph2)  [rad/s^2, body]

    Each parameter is ``(3,)`` (all agents) or ``(N,3)``; ``n`` fixes N when all are ``(3,)``.
    """

    _cos2 = True


class PaperSinusoids(_Sinusoids):
    """The paper's nominal disturbances (controllers/README.md §3)::

        D1 = a1 * sin(w1 t)  [m/s^2, world]      D2 = a2 * cos(w2 t)  [rad/s^2, body]

    ``a1, w1, a2, w2`` are ``(N,3)``; frequencies in rad/s, >= 0. :meth:`paper` gives the table of controllers/README.md §3.
    """

    _cos2 = True

    def __init__(self, a1: ArrayLike, w1: ArrayLike, a2: ArrayLike, w2: ArrayLike) -> None:
        super().__init__(a1, w1, a2, w2)

    @classmethod
    def paper(cls) -> PaperSinusoids:
        """The controllers/README.md §3 values for the paper's four agents."""
        return cls(PAPER_A1, PAPER_W1, PAPER_A2, PAPER_W2)


class StrongDisturbance(_Sinusoids):
    """The controllers/README.md §3 strong case, the same for every agent::

        D1 = A [sin 0.2t, sin 0.3t, sin 0.05t]     D2 = A [sin 0.5t, sin 0.1t, sin 0.4t]

    with ``A = amplitude`` (100 in the paper). ``position``/``attitude`` switch the D1/D2 parts
    (controllers/README.md §14: the attitude part alone is flyable, both together are not).
    """

    W1 = (0.2, 0.3, 0.05)
    W2 = (0.5, 0.1, 0.4)

    def __init__(
        self, n: int = 4, *, amplitude: float = 100.0, position: bool = True, attitude: bool = True
    ) -> None:
        if not np.isfinite(amplitude):
            raise ValueError(f"StrongDisturbance.amplitude: must be finite, got {amplitude!r}")
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise ValueError(f"StrongDisturbance.n: must be an integer >= 1, got {n!r}")
        ones = np.ones((int(n), 3))
        self.amplitude = float(amplitude)
        super().__init__(
            ones * (amplitude if position else 0.0),
            ones * self.W1,
            ones * (amplitude if attitude else 0.0),
            ones * self.W2,
            n=int(n),
        )


class CustomDisturbance(Disturbance):
    """A user function ``fn(t, state) -> (D1 (N,3), D2 (N,3))``, evaluated per step in Python.

    Its outputs are checked every call: a wrong shape or a non-finite value raises ``ValueError``
    naming the disturbance and the time, rather than letting a NaN into the physics. ``n=None``
    accepts any number of agents (the state's).
    """

    python_only = True

    def __init__(self, fn: Callable, n: int | None = None, name: str | None = None) -> None:
        if not callable(fn):
            raise ValueError(f"CustomDisturbance.fn: must be callable, got {type(fn).__name__}")
        super().__init__(n)
        self.fn = fn
        self._label = name or getattr(fn, "__name__", "fn")

    @property
    def name(self) -> str:
        """``CustomDisturbance(<the function's name>)``, so an error names the user's function."""
        return f"CustomDisturbance({self._label})"

    def per_step(self, t: float, state) -> Pair:
        """The user function's ``(D1, D2)`` at ``(t, state)``, checked for shape ``(N,3)`` and finiteness
        (ValueError naming ``t`` and the agent)."""
        n = state.pos.shape[0]
        out = self.fn(t, state)
        if not (isinstance(out, tuple) and len(out) == 2):
            raise ValueError(f"{self.name}: must return a pair (D1, D2), got {type(out).__name__}")
        result = []
        for label, value in zip(("D1", "D2"), out):
            arr = np.asarray(value, dtype=float)
            if arr.shape != (n, 3):
                raise ValueError(f"{self.name}: {label} must have shape ({n}, 3), got {arr.shape} at t={t}")
            if not np.isfinite(arr).all():
                i = int(np.argwhere(~np.isfinite(arr))[0, 0])
                raise ValueError(f"{self.name}: {label}[{i}] is not finite at t={t}: {arr[i].tolist()}")
            result.append(arr)
        return result[0], result[1]


class DisturbanceSum(Disturbance):
    """The sum of several disturbances. Wind velocities add; at most one drag model may be present
    (drag is nonlinear in the *total* relative airspeed, so two drag models cannot simply be summed)."""

    def __init__(self, *terms: Disturbance) -> None:
        flat: list[Disturbance] = []
        for term in terms:
            if not isinstance(term, Disturbance):
                raise ValueError(f"DisturbanceSum: terms must be disturbances, got {type(term).__name__}")
            flat.extend(term.terms if isinstance(term, DisturbanceSum) else [term])
        if not flat:
            raise ValueError("DisturbanceSum: needs at least one term")
        sizes = {term.n for term in flat if term.n is not None}
        if len(sizes) > 1:
            raise ValueError(f"DisturbanceSum: terms are for different numbers of agents {sorted(sizes)}")
        drags = [term.drag for term in flat if term.drag is not None]
        for other in drags[1:]:
            if not drags[0].same_as(other):
                raise ValueError("DisturbanceSum: terms carry different drag models; give all wind terms the same one")
        super().__init__(sizes.pop() if sizes else None)
        self.terms = tuple(flat)
        self.drag = drags[0] if drags else None
        self.python_only = any(term.python_only for term in flat)

    def time_series(self, t: ArrayLike) -> Pair:
        """The terms' time series added."""
        t = sample_times(self.name, t)
        n = self._n_or_fail()
        D1 = np.zeros((t.shape[0], n, 3))
        D2 = np.zeros_like(D1)
        for term in self.terms:
            d1, d2 = term._time_series_n(t, n)
            D1 += d1
            D2 += d2
        return D1, D2

    def wind_velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """The terms' wind velocities added (the one drag model acts on their total)."""
        t = sample_times(self.name, t)
        n = self._n_or_fail()
        w = np.zeros((t.shape[0], n, 3))
        for term in self.terms:
            w += term._wind_n(t, n)
        return w

    def _time_series_n(self, t, n: int) -> Pair:
        if self.n is None:
            return super()._time_series_n(t, n)
        return self.time_series(t)

    def per_step(self, t: float, state) -> Pair | None:
        """The terms' python-only parts added; None when no term has one (the fast loop stays available)."""
        if not self.python_only:
            return None
        n = state.pos.shape[0]
        D1, D2 = np.zeros((n, 3)), np.zeros((n, 3))
        for term in self.terms:
            extra = term.per_step(t, state)
            if extra is not None:
                D1 += extra[0]
                D2 += extra[1]
        return D1, D2
