"""Seeded random streams a compiled per-step kernel can draw from without allocating.

A stream is a 64-bit key and a counter: draw ``c`` of stream ``key`` is
``splitmix64(key + c · φ)`` (Steele, Lea & Flood 2014, "Fast splittable pseudorandom number
generators"; the finaliser of Java's SplittableRandom, φ = 0x9E3779B97F4A7C15), a
counter-based generator, so a stream's draws depend only on its key and how many draws it has
made, never on other streams, the chunking of the run or the process it runs in (the local pool
and Ray give the same packets). Keys come from numpy's ``SeedSequence`` of the scenario seed,
a tag naming the model, and the agent or link index (:func:`stream_keys`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["stream_keys", "uniform", "normal", "next_uniform", "next_normal"]

_PHI = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_NORMAL = np.uint64(0xD1B54A32D192ED03)  # normals draw from the key xor this: apart from the uniforms
_TWO53 = 1.0 / 9007199254740992.0  # 2^-53


def stream_keys(seed: int, tag: int, count: int) -> np.ndarray:
    """``count`` independent stream keys ``(count,) uint64`` for model ``tag`` of a run seeded ``seed``."""
    return np.array([np.random.SeedSequence(entropy=int(seed), spawn_key=(int(tag), i)).generate_state(1, np.uint64)[0]
                     for i in range(count)], dtype=np.uint64)


@numba.njit(cache=True, inline="always")
def uniform(key, counter):
    """Draw ``counter`` of stream ``key``: uniform on the open interval (0, 1)."""
    z = np.uint64(key) + np.uint64(counter + 1) * _PHI
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    z = z ^ (z >> _S31)
    return (float(z >> _S11) + 0.5) * _TWO53


@numba.njit(cache=True, inline="always")
def normal(key, counter):
    """A standard normal from draws ``2·counter`` and ``2·counter + 1`` of the key's normal stream
    (Box–Muller, cosine branch)."""
    k2 = np.uint64(key) ^ _NORMAL
    u1 = uniform(k2, 2 * counter)
    u2 = uniform(k2, 2 * counter + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@numba.njit(cache=True, inline="always")
def next_uniform(keys, counters, s):
    """The next uniform of stream ``s`` (``keys (S,) uint64``, ``counters (S,) int64`` advanced)."""
    c = counters[s]
    counters[s] = c + 1
    return uniform(keys[s], c)


@numba.njit(cache=True, inline="always")
def next_normal(keys, counters, s):
    """The next standard normal of stream ``s`` (its counter advanced by one)."""
    c = counters[s]
    counters[s] = c + 1
    return normal(keys[s], c)
