"""Directed links with latency, loss, range and capacity: the pure kernels of both channels.

One :class:`LinkModel` (the numbers of a :class:`~quavmj.config.tables.sensing.LinkSpec`, in
physics steps) is shared by every link of a channel; each link has its own random stream and its
own in-flight slots in a :class:`Links` record. A packet sent at step ``s`` over link ``e``:

1. **capacity** (at the sender, :func:`take_token`): a token bucket of depth one packet refilled at
   ``capacity`` packets/s; without a token the packet is dropped (never queued);
2. **range**: beyond ``max_range`` the link is out of range (``OUT_OF_RANGE``);
3. **loss**: Bernoulli ``p``, or the Gilbert–Elliott chain of the link stepped once per packet;
4. **path loss** (``"pathloss"``): gz-sim RFComms (``src/systems/rf_comms/RFComms.cc``):
   ``PL = l0 + 10 n log10(d) + N(0, σ²)`` dB, ``P_rx = P_tx − PL`` dBm, ``BER = erfc(√(P_rx/N0))``
   (mW), ``PER = 1 − (1 − BER)^bits``; lost with probability PER;
5. **latency**: ``latency + J`` rounded to whole steps, J >= 0 from the jitter distribution
   (capped at 10 scale parameters); the packet is delivered at the first step >= s + delay.

:func:`deliver` hands the receiver the newest packet arrived by step k if it is newer than the
one it holds (packets may overtake one another; older ones are counted ``stale``). Per link it
counts what was sent, delivered, lost, out of range, dropped for capacity, stale, and the
delivery latency (sum, max) and the longest gap between used packets.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from quavmj.config.tables.sensing import JITTER_DISTRIBUTIONS, LinkSpec, steps_of
from quavmj.physics.random_streams import next_normal, next_uniform

__all__ = ["LinkModel", "Links", "link_model", "make_links", "attempt", "enqueue", "deliver", "take_token",
           "refill_tokens", "packet_error_rate", "LOST", "OUT_OF_RANGE", "STAT_FIELDS", "dropped", "link_stats"]

LOST, OUT_OF_RANGE = -1, -2
LOSS_NONE, LOSS_BERNOULLI, LOSS_GE = 0, 1, 2
RANGE_NONE, RANGE_DISK, RANGE_PATHLOSS = 0, 1, 2
_JITTER_CAP = 10.0  # jitter draws are capped at this many scale parameters


class LinkModel(NamedTuple):
    """A channel's link parameters, times in physics steps (scalars: free to pass to a kernel)."""

    latency: float  # steps, the fixed part
    jitter: float  # steps, the scale of the random part
    jitter_kind: int  # index into JITTER_DISTRIBUTIONS
    loss_kind: int
    p: float
    p_gb: float
    p_bg: float
    loss_good: float
    loss_bad: float
    range_kind: int
    max_range: float  # m
    exponent: float
    l0: float  # dB
    sigma_db: float  # dB
    tx_power: float  # dBm
    noise_floor: float  # dBm
    bits: float
    n0: float  # mW, the noise floor's power
    pl_clear: float  # dB, a path loss at or below which the packet error rate is exactly 0 (_clear_path_loss)
    capacity: float  # packets per step (0: unlimited)
    max_delay: int  # steps, the longest delay a packet can have


def _noise_power(noise_floor: float) -> float:
    """The noise floor [dBm] in mW."""
    return 1e-3 * 10.0 ** (noise_floor / 10.0)


@numba.njit(cache=True, inline="always")
def _ber(tx_power, n0, pl):
    """QPSK bit error rate at path loss ``pl`` [dB]: received power ``tx_power − pl`` [dBm] in mW over
    the noise power ``n0`` [mW] (the kernel's formula; :func:`_clear_path_loss` bisects on it)."""
    p_rx = 1e-3 * 10.0 ** ((tx_power - pl) / 10.0)  # mW
    return math.erfc(math.sqrt(p_rx / n0))


def _clear_path_loss(tx_power: float, n0: float, margin_db: float = 1.0) -> float:
    """A path loss [dB] below which the QPSK bit error rate underflows to exactly 0, so that the packet
    error rate is exactly 0: the largest such loss found by bisection, less ``margin_db``.

    Why: at formation distances the received power is 70 dB above the threshold, and the error-rate
    formula's six transcendental calls per packet, edge and step then compute an exact 0. The 1 dB
    margin puts the threshold where erfc's argument is 12 % beyond its underflow, far from any rounding.
    """
    lo, hi = -1000.0, 1000.0  # ber(lo) == 0, ber(hi) > 0 for any real radio
    if _ber(tx_power, n0, lo) != 0.0:
        return -math.inf
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _ber(tx_power, n0, mid) == 0.0:
            lo = mid
        else:
            hi = mid
    return lo - margin_db


def link_model(spec: LinkSpec, h: float) -> LinkModel:
    """The kernel form of a channel's :class:`LinkSpec` at physics step ``h`` [s]."""
    jitter_kind = JITTER_DISTRIBUTIONS.index(spec.jitter_dist)
    jit = spec.jitter / h if jitter_kind else 0.0
    span = {0: 0.0, 1: 1.0}.get(jitter_kind, _JITTER_CAP)
    r, loss = spec.range, spec.loss
    n0 = _noise_power(r.noise_floor)
    return LinkModel(
        latency=spec.latency / h, jitter=jit, jitter_kind=jitter_kind,
        loss_kind=("none", "bernoulli", "gilbert_elliott").index(loss.kind), p=loss.p, p_gb=loss.p_gb,
        p_bg=loss.p_bg, loss_good=loss.loss_good, loss_bad=loss.loss_bad,
        range_kind=("none", "disk", "pathloss").index(r.kind), max_range=r.max_range, exponent=r.exponent,
        l0=r.l0, sigma_db=r.sigma_db, tx_power=r.tx_power, noise_floor=r.noise_floor, bits=8.0 * r.packet_bytes,
        n0=n0, pl_clear=_clear_path_loss(r.tx_power, n0),
        capacity=0.0 if spec.capacity is None else spec.capacity * h,
        max_delay=steps_of(spec.latency + span * spec.jitter, h) + 1,
    )


class Links(NamedTuple):
    """The mutable state of E links: random streams, in-flight slots ``(E, Q)`` (send and due
    step, -1 = free), the Gilbert–Elliott state, what each receiver holds, and the counts."""

    keys: np.ndarray  # (E,) uint64
    counters: np.ndarray  # (E,) int64
    bad: np.ndarray  # (E,) int64, 1 = Gilbert-Elliott bad state
    q_send: np.ndarray  # (E,Q) int64
    q_due: np.ndarray  # (E,Q) int64
    held: np.ndarray  # (E,) int64, send step of the packet the receiver uses (-1: none yet)
    stats: np.ndarray  # (E, len(STAT_FIELDS)) int64
    tokens: np.ndarray  # (S,) packets, one bucket per sender (or one for the channel)


#: Columns of ``Links.stats``.
STAT_FIELDS = ("sent", "delivered", "lost", "out_of_range", "dropped_capacity", "stale", "overflow",
               "latency_sum", "latency_max", "last_used", "longest_gap")
(SENT, DELIVERED, LOSTC, OOR, CAP, STALE, OVERFLOW, LAT_SUM, LAT_MAX, LAST_USED, GAP) = range(len(STAT_FIELDS))


@numba.njit(cache=True, inline="always")
def dropped(stats, e):
    """Packets of link ``e`` that never arrived: lost, out of range, over capacity or over the slots."""
    return stats[e, LOSTC] + stats[e, OOR] + stats[e, CAP] + stats[e, OVERFLOW]


def make_links(model: LinkModel, keys: np.ndarray, every: int, buckets: int) -> Links:
    """State for ``len(keys)`` links whose senders send at most every ``every`` steps."""
    e = len(keys)
    q = model.max_delay // max(1, every) + 2
    stats = np.zeros((e, len(STAT_FIELDS)), np.int64)
    return Links(np.asarray(keys, np.uint64), np.zeros(e, np.int64), np.zeros(e, np.int64),
                 np.full((e, q), -1, np.int64), np.full((e, q), -1, np.int64), np.full(e, -1, np.int64), stats,
                 np.ones(max(1, buckets)))


@numba.njit(cache=True, inline="always")
def refill_tokens(m, tokens):
    """Once per step: every bucket gains ``capacity`` packets, up to a depth of one packet."""
    if m.capacity > 0.0:
        for s in range(tokens.shape[0]):
            tokens[s] = min(1.0, tokens[s] + m.capacity)


@numba.njit(cache=True, inline="always")
def take_token(m, tokens, s):
    """Whether sender (bucket) ``s`` may send now; takes its token if so."""
    if m.capacity <= 0.0:
        return True
    if tokens[s] >= 1.0 - 1e-9:
        tokens[s] -= 1.0
        return True
    return False


@numba.njit(cache=True)
def packet_error_rate(m, d, shadow_db):
    """PER of one packet at distance ``d`` [m] with shadowing ``shadow_db`` [dB] (RFComms)."""
    pl = m.l0 + 10.0 * m.exponent * math.log10(max(d, 1e-3)) + shadow_db
    if pl <= m.pl_clear:  # the bit error rate underflows: exactly 0 (_clear_path_loss)
        return 0.0
    ber = _ber(m.tx_power, m.n0, pl)
    if ber >= 1.0:
        return 1.0
    return 1.0 - math.exp(m.bits * math.log1p(-ber))


@numba.njit(cache=True, inline="always")
def _jitter(m, keys, counters, e):
    kind = m.jitter_kind
    if kind == 0 or m.jitter <= 0.0:
        return 0.0
    if kind == 1:
        return m.jitter * next_uniform(keys, counters, e)
    if kind == 2:
        x = -m.jitter * math.log(next_uniform(keys, counters, e))
    else:
        x = abs(m.jitter * next_normal(keys, counters, e))
    return min(x, _JITTER_CAP * m.jitter)


@numba.njit(cache=True, inline="always")
def attempt(m, L, e, d):
    """A packet over link ``e`` at distance ``d`` [m]: its delay in steps, or LOST / OUT_OF_RANGE
    (counted in ``L.stats``; the caller has already passed the capacity check and counted it sent)."""
    st = L.stats
    if m.range_kind != RANGE_NONE and d > m.max_range:
        st[e, OOR] += 1
        return OUT_OF_RANGE
    keys, ctr = L.keys, L.counters
    lost = False
    if m.loss_kind == LOSS_BERNOULLI:
        lost = next_uniform(keys, ctr, e) < m.p
    elif m.loss_kind == LOSS_GE:
        u = next_uniform(keys, ctr, e)
        if L.bad[e] == 1:
            if u < m.p_bg:
                L.bad[e] = 0
        elif u < m.p_gb:
            L.bad[e] = 1
        lost = next_uniform(keys, ctr, e) < (m.loss_bad if L.bad[e] == 1 else m.loss_good)
    if not lost and m.range_kind == RANGE_PATHLOSS:
        shadow = m.sigma_db * next_normal(keys, ctr, e) if m.sigma_db > 0.0 else 0.0
        lost = next_uniform(keys, ctr, e) < packet_error_rate(m, d, shadow)
    if lost:
        st[e, LOSTC] += 1
        return LOST
    return int(math.floor(m.latency + _jitter(m, keys, ctr, e) + 0.5))


@numba.njit(cache=True, inline="always")
def enqueue(L, e, k, delay):
    """Put the packet sent at step k with ``delay`` steps in flight on link ``e``."""
    qs, qd = L.q_send, L.q_due
    for q in range(qs.shape[1]):
        if qs[e, q] < 0:
            qs[e, q] = k
            qd[e, q] = k + delay
            return
    L.stats[e, OVERFLOW] += 1  # no free slot: cannot happen with the slots make_links sizes


@numba.njit(cache=True, inline="always")
def deliver(L, e, k):
    """Packets of link ``e`` due by step k arrive; returns the send step of the newest one if it is
    newer than the one held (the receiver takes it), else -1."""
    qs, qd, st = L.q_send, L.q_due, L.stats
    best = -1
    for q in range(qs.shape[1]):
        s = qs[e, q]
        if s >= 0 and qd[e, q] <= k:
            qs[e, q] = -1
            st[e, DELIVERED] += 1
            lat = k - s
            st[e, LAT_SUM] += lat
            if lat > st[e, LAT_MAX]:
                st[e, LAT_MAX] = lat
            if s > best:
                if best >= 0:
                    st[e, STALE] += 1
                best = s
            else:
                st[e, STALE] += 1
    if best < 0:
        return -1
    if best <= L.held[e]:
        st[e, STALE] += 1
        return -1
    last = st[e, LAST_USED] if L.held[e] >= 0 else 0
    if k - last > st[e, GAP]:
        st[e, GAP] = k - last
    st[e, LAST_USED] = k
    L.held[e] = best
    return best


def link_stats(L: Links, e: int, k_end: int, h: float) -> dict:
    """One link's counts as summary.json has them (times in s)."""
    row = {f: int(L.stats[e, i]) for i, f in enumerate(STAT_FIELDS)}
    used = row["last_used"] if L.held[e] >= 0 else 0
    delivered = row["delivered"]
    return {
        "sent": row["sent"], "delivered": delivered,
        "dropped": int(dropped(L.stats, e)),
        "lost": row["lost"], "out_of_range": row["out_of_range"], "dropped_capacity": row["dropped_capacity"],
        "stale": row["stale"],
        "latency_mean_s": row["latency_sum"] / delivered * h if delivered else None,
        "latency_max_s": row["latency_max"] * h if delivered else None,
        "longest_gap_s": max(row["longest_gap"], k_end - used) * h,
    }
