"""The environments' reward and observation against hand values (issue 39).

The reward by hand on a state that violates a constraint (the existing check flies a hover, where
every margin is positive and the margin term is zero); properties of the reward with hypothesis:
a violation never raises it, each agent's reward is its own row's; the observation's attitude is
the state's quaternion in (w, x, y, z) order, at an initial yaw where that order matters.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from quavmj.envs.reward import RewardWeights, reward

FINITE = st.floats(-5.0, 5.0)


def test_reward_by_hand_with_a_violated_margin():
    w = RewardWeights(tracking=1.0, velocity=0.1, margin=10.0, effort=0.01, alive=0.5, termination=10.0)
    pos_err = np.array([[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]])
    vel_err = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    margins = np.array([[0.3, -0.05, 0.1, 0.2], [-0.2, 0.1, -0.1, 0.0]])  # agent 1: two groups violated
    action = np.array([[0.5, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    r = reward(pos_err, vel_err, margins, action, False, w)
    # agent 0: 0.5 - 0.01 - 0.1 - 10*0.05 - 0.01*0.25 = -0.1125; agent 1: 0.5 - 0.04 - 10*0.3 - 0.01 = -2.55
    want = np.array([0.5 - 0.01 - 0.1 - 0.5 - 0.0025, 0.5 - 0.04 - 3.0 - 0.01])
    assert np.allclose(r, want, rtol=0, atol=1e-12), f"reward {r.tolist()}, by hand {want.tolist()}"
    r_end = reward(pos_err, vel_err, margins, action, True, w)
    assert np.allclose(r_end, want - 10.0, rtol=0, atol=1e-12), f"terminating step {r_end.tolist()}"


def test_distance_term_by_hand_and_its_slope_at_the_reference():
    """distance·|e_p| (a 3-4-5 error: |e| = 0.5 m) on top of the other terms; 0 by default (today's reward)."""
    pos_err = np.array([[0.3, 0.4, 0.0], [0.0, 0.0, 0.0]])
    zeros3, margins, action = np.zeros((2, 3)), np.ones((2, 4)), np.zeros((2, 4))
    base = RewardWeights(tracking=5.0, velocity=0.0, effort=0.0, alive=5.0)
    with_d = RewardWeights(tracking=5.0, distance=4.0, velocity=0.0, effort=0.0, alive=5.0)
    r0 = reward(pos_err, zeros3, margins, action, False, base)
    r1 = reward(pos_err, zeros3, margins, action, False, with_d)
    np.testing.assert_allclose(r0, [5.0 - 5.0 * 0.25, 5.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r1, [5.0 - 5.0 * 0.25 - 4.0 * 0.5, 5.0], rtol=0, atol=1e-12)
    assert RewardWeights().distance == 0.0
    # the slope at 1 cm: the quadratic term's is 2·5·0.01 = 0.1 per m, the distance term's stays 4
    e = np.array([[0.01, 0.0, 0.0]])
    slope = (reward(e * 1.001, zeros3[:1], margins[:1], action[:1], False, with_d)
             - reward(e, zeros3[:1], margins[:1], action[:1], False, with_d)) / (0.001 * 0.01)
    np.testing.assert_allclose(slope, -(4.0 + 0.1), rtol=1e-3)
    with pytest.raises(ValueError, match="reward.distance"):
        RewardWeights(distance=-1.0)


@settings(max_examples=25, deadline=None)
@given(pos=arrays(float, (3, 3), elements=FINITE), vel=arrays(float, (3, 3), elements=FINITE),
       margins=arrays(float, (3, 4), elements=FINITE), action=arrays(float, (3, 4), elements=st.floats(-1, 1)),
       deeper=st.floats(0.0, 3.0), agent=st.integers(0, 2), group=st.integers(0, 3))
def test_a_deeper_violation_never_raises_the_reward_and_only_the_agents_own(pos, vel, margins, action, deeper,
                                                                           agent, group):
    w = RewardWeights(alive=1.0)
    base = reward(pos, vel, margins, action, False, w)
    worse = margins.copy()
    worse[agent, group] = min(worse[agent, group], 0.0) - deeper
    after = reward(pos, vel, worse, action, False, w)
    lost = base[agent] - after[agent]
    assert lost == pytest.approx(w.margin * (-worse[agent, group] - max(0.0, -margins[agent, group])), abs=1e-9), (
        f"margin {margins[agent, group]} -> {worse[agent, group]}: reward {base[agent]} -> {after[agent]}")
    assert lost >= -1e-12
    others = np.arange(3) != agent
    assert np.array_equal(base[others], after[others])


@settings(max_examples=15, deadline=None)
@given(pos=arrays(float, (4, 3), elements=FINITE), vel=arrays(float, (4, 3), elements=FINITE),
       margins=arrays(float, (4, 4), elements=FINITE), action=arrays(float, (4, 4), elements=st.floats(-1, 1)),
       perm=st.permutations(range(4)))
def test_permuting_the_agents_permutes_their_rewards(pos, vel, margins, action, perm):
    w = RewardWeights()
    p = list(perm)
    r = reward(pos, vel, margins, action, False, w)
    rp = reward(pos[p], vel[p], margins[p], action[p], False, w)
    assert np.allclose(rp, r[p], rtol=1e-14, atol=1e-14)


def test_the_observed_attitude_is_the_states_quaternion_w_first():
    pytest.importorskip("gymnasium", reason="the environments need the rl extra: pip install -e '.[rl]'")
    from quavmj.envs import FormationEnv

    yaw = np.array([0.5, -1.0, 2.0, 0.0])
    env = FormationEnv("paper", {"duration": 0.05, "agents.init_euler": [[0.0, 0.0, y] for y in yaw]})
    obs, _ = env.reset()
    q = obs[:, 6:10]
    want = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=1)  # (w, x, y, z) of a yaw
    assert np.allclose(q, want, rtol=0, atol=1e-9), f"observed quaternions {q.round(4).tolist()}, (w,x,y,z) {want.round(4).tolist()}"
    assert math.isclose(float(np.linalg.norm(q[0])), 1.0, rel_tol=1e-9)
