"""The environments' observation (``quavmj.envs.spaces.Observer``) against its table, agent by agent,
for exact and received neighbours; each call returns a fresh array. Needs the ``rl`` extra (the
``quavmj.envs`` package imports gymnasium)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium", reason="quavmj.envs needs the rl extra: pip install -e '.[rl]'")

from quavmj.envs.spaces import Observer, obs_size, others_index, received_view  # noqa: E402


def _state(rng, n):
    q = rng.normal(size=(n, 4))
    return (rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), q / np.linalg.norm(q, axis=1, keepdims=True),
            rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))


def _by_the_table(pos, vel, quat, euler, omega, y0, v0, a0, offsets, lo, hi, received):
    """Agent by agent, as the module docstring's table reads (``received``: {(i, j): (p̂_j, v̂_j)} or None)."""
    n = pos.shape[0]
    rows = []
    for i in range(n):
        e_i = pos[i] - (y0 + offsets[i])
        neighbours = []
        for j in range(n):
            if j == i:
                continue
            if received is None:
                p_j, v_j = pos[j], vel[j]
            elif (i, j) in received:
                p_j, v_j = received[(i, j)]
            else:
                neighbours.append(np.zeros(6))
                continue
            neighbours.append(np.r_[(p_j - pos[i]) - (offsets[j] - offsets[i]), v_j - vel[i]])
        states = (pos[i], vel[i], euler[i], omega[i])
        margins = [min(min(hi[i, g, a] - x[a], x[a] - lo[i, g, a]) for a in range(3)) for g, x in enumerate(states)]
        rows.append(np.concatenate([e_i, vel[i] - v0, quat[i], omega[i], y0 - pos[i], v0, a0, *neighbours, margins]))
    return np.array(rows)


def test_observation_is_the_table_for_exact_and_received_neighbours():
    rng = np.random.default_rng(5)
    n = 4
    offsets = rng.normal(size=(n, 3))
    high = np.full((n, obs_size(n)), 1e9)
    lo, hi = -rng.uniform(1, 2, (n, 4, 3)), rng.uniform(1, 2, (n, 4, 3))
    y0, v0, a0 = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    # in-edges (CSR, receiver-major): 0 <- 1; 1 <- 0, 3; 2 <- nothing; 3 <- 2
    indptr, indices = np.array([0, 1, 3, 3, 4]), np.array([1, 0, 3, 2])
    rx_pos, rx_vel = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    received = {(0, 1): (rx_pos[0], rx_vel[0]), (1, 0): (rx_pos[1], rx_vel[1]), (1, 3): (rx_pos[2], rx_vel[2]),
                (3, 2): (rx_pos[3], rx_vel[3])}
    for view, table in ((None, None), (received_view(indptr, indices, rx_pos, rx_vel), received)):
        observer = Observer(offsets, high, others_index(n), view)
        first = None
        for _ in range(3):  # the buffers are reused: every call must stand on its own
            pos, vel, quat, euler, omega = _state(rng, n)
            obs, parts = observer(pos, vel, quat, euler, omega, y0, v0, a0, lo, hi)
            want = _by_the_table(pos, vel, quat, euler, omega, y0, v0, a0, offsets, lo, hi, table)
            np.testing.assert_allclose(obs, want, rtol=0, atol=1e-12)
            np.testing.assert_allclose(parts["margins"], want[:, -4:], rtol=0, atol=1e-12)
            np.testing.assert_allclose(parts["pos_err"], want[:, :3], rtol=0, atol=1e-12)
            if first is None:
                first, kept = obs, obs.copy()
        assert np.array_equal(first, kept)  # a returned observation is not overwritten by later calls


def test_observation_is_clipped_to_the_space_and_non_finite_becomes_zero():
    n = 2
    offsets = np.zeros((n, 3))
    high = np.full((n, obs_size(n)), 0.5)
    observer = Observer(offsets, high, others_index(n))
    pos = np.array([[10.0, 0.0, 0.0], [np.nan, 0.0, 0.0]])
    z = np.zeros((n, 3))
    quat = np.tile([1.0, 0, 0, 0], (n, 1))
    lo, hi = -np.ones((n, 4, 3)), np.ones((n, 4, 3))
    obs, _ = observer(pos, z, quat, z, z, np.zeros(3), np.zeros(3), np.zeros(3), lo, hi)
    assert np.isfinite(obs).all() and (np.abs(obs) <= 0.5).all()
    assert obs[0, 0] == 0.5 and obs[1, 0] == 0.0
