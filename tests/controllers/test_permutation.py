"""Permuting the agents permutes the controller's outputs (issue 39, a metamorphic relation).

The formation law is equivariant under relabelling the agents *together with the graph*: agent i of
the relabelled scenario is agent ``perm[i]`` of the paper's, its offset ``chi[perm[i]]``, its
in-neighbours the relabelled ones (``A'[i, j] = A[perm[i], perm[j]]``, ``b'[i] = b[perm[i]]``).
Then every command and internal signal of agent i is agent perm[i]'s, step after step. Relabelling
the agents without the graph is not a symmetry (agent 0 is the one the leader pins), and the test
checks that it is seen. A bug that reads a neighbour's row by the wrong index (a_ji for a_ij, the
agent's own offset for its neighbour's) breaks the relation on the paper's asymmetric graph.
"""

from __future__ import annotations

import numpy as np

from quavmj.config.scenario import load_scenario
from quavmj.controllers.interface import Observation
from quavmj.simulation import controller_binding as binding
from quavmj.simulation.compose import build_controller, build_graph
from quavmj.simulation.prepared import prepare

PERM = [2, 0, 3, 1]


def _observations(w, steps: int, rng):
    """A sequence of observations near the initial state, each agent moved differently."""
    base = binding.observation(w, 0)
    out = []
    for k in range(steps):
        d = rng.normal(scale=0.05, size=(4, 3))
        out.append(base._replace(pos=base.pos + d * (k + 1), vel=base.vel + d, omega=base.omega + 0.1 * d,
                                 leader_pos=w.leader_pos[k], leader_vel=w.leader_vel[k], leader_acc=w.leader_acc[k]))
    return out


def _permuted(obs: Observation, p) -> Observation:
    return obs._replace(**{f: getattr(obs, f)[p] for f in ("pos", "vel", "euler", "omega", "quat", "R")})


def _fly(sc, observations, airframe, h):
    ctrl = build_controller(sc)
    ctrl.reset(0.0, observations[0], airframe, h)
    thrust, torque = np.zeros(4), np.zeros((4, 3))
    rows = []
    for k, obs in enumerate(observations):
        ctrl.step(k, k * h, obs, thrust, torque)
        rows.append((thrust.copy(), torque.copy(), ctrl.signals.copy()))
    return rows


def _relabelled(sc, p, graph: bool):
    a, b = build_graph(sc).arrays()
    overrides = {"agents.offsets": np.asarray(sc.agents.offsets)[p].tolist()}
    if graph:
        overrides.update({"graph.kind": "custom", "graph.adjacency": a[np.ix_(p, p)].tolist(),
                          "graph.pinning": b[p].tolist()})
    return load_scenario(sc, overrides)


def test_relabelling_agents_and_graph_together_relabels_every_output():
    sc = load_scenario("paper", {"duration": 0.05})
    run = prepare(sc, None, None)
    h = sc.physics.timestep
    airframe = binding.airframe(run.w, sc)
    observations = _observations(run.w, 12, np.random.default_rng(8))
    ref = _fly(sc, observations, airframe, h)
    got = _fly(_relabelled(sc, PERM, graph=True), [_permuted(o, PERM) for o in observations], airframe, h)
    for k, ((t0, q0, s0), (t1, q1, s1)) in enumerate(zip(ref, got)):
        assert np.allclose(t1, t0[PERM], rtol=1e-10, atol=1e-12), f"step {k}: thrust {t1}, relabelled {t0[PERM]}"
        assert np.allclose(q1, q0[PERM], rtol=1e-10, atol=1e-12), f"step {k}: torque {q1.tolist()}"
        assert np.allclose(s1, s0[PERM], rtol=1e-9, atol=1e-11), f"step {k}: signals differ"
    # without the graph it is another formation: agent 0 (pinned) is now the paper's agent 2
    other = _fly(_relabelled(sc, PERM, graph=False), [_permuted(o, PERM) for o in observations], airframe, h)
    assert not np.allclose(other[-1][2], ref[-1][2][PERM], rtol=1e-6, atol=1e-9)
