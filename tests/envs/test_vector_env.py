"""``FormationVectorEnv`` (issue 19): the same batches as gymnasium's ``SyncVectorEnv`` of the same
environments, autoreset included, over one worker process and over two, every step's arrays its own;
its bad input; a worker that dies. Needs the ``rl`` extra."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium", reason="the environments need the rl extra: pip install -e '.[rl]'")

from quavmj.envs import FormationEnv  # noqa: E402
from quavmj.envs.vector import FormationVectorEnv  # noqa: E402

#: Short episodes, so that a dozen steps see truncations, terminations and autoresets.
KW = {"scenario": "paper", "overrides": {"duration": 0.06}}


@pytest.mark.parametrize("n, workers", [(3, 2), (5, 3)])  # (5, 3): two worker processes, each its own answers
def test_batches_equal_sync_vector_env_with_autoreset_and_terminations(n, workers):
    sync = gymnasium.vector.SyncVectorEnv([lambda: FormationEnv(**KW)] * n)
    vec = FormationVectorEnv(n, workers, **KW)
    try:
        assert vec.observation_space == sync.observation_space and vec.action_space == sync.action_space
        rng = np.random.default_rng(3)
        results = [(vec.reset(seed=11), sync.reset(seed=11))]
        ended = terminated = 0
        for _ in range(16):
            a = rng.uniform(-1.0, 1.0, vec.action_space.shape)
            # the first and the last copy fly on (truncated), the others tumble: at (5, 3) the last
            # worker's copy keeps its strings while the other worker's change
            a[[0, -1]] = rng.uniform(-0.05, 0.05, a[[0, -1]].shape)
            ours, theirs = vec.step(a), sync.step(a)
            results.append((ours, theirs))
            ended += int(np.sum(theirs[2] | theirs[3]))
            terminated += int(np.sum(theirs[2]))
        assert ended >= 4 and terminated >= 1  # episodes ended and restarted within the test
        for ours, theirs in results:
            for x, y in zip(ours[:-1], theirs[:-1]):
                assert x.dtype == y.dtype and np.array_equal(x, y)
            assert ours[-1].keys() == theirs[-1].keys()
            for key, y in theirs[-1].items():
                x = ours[-1][key]
                assert x.dtype == y.dtype and x.shape == y.shape, key
                assert all(a == b for a, b in zip(x.ravel(), y.ravel())), key
        assert any("message" in ours[-1] for ours, _ in results)  # a termination's message, batched
        for j, (later, _) in enumerate(results):  # every step's arrays are its own
            for earlier, _ in results[:j]:
                for key, x in later[-1].items():
                    assert key not in earlier[-1] or not np.may_share_memory(x, earlier[-1][key]), key
    finally:
        vec.close()
        sync.close()


def test_bad_input_is_one_clear_error():
    with pytest.raises(ValueError, match="num_envs"):
        FormationVectorEnv(0, 1, **KW)
    with pytest.raises(ValueError, match="workers"):
        FormationVectorEnv(2, 3, **KW)
    with pytest.raises(ValueError, match="render_mode"):
        FormationVectorEnv(2, 1, render_mode="rgb_array", **KW)
    vec = FormationVectorEnv(2, 1, **KW)
    try:
        vec.reset(seed=0)
        with pytest.raises(ValueError, match=r"expected shape \(2, 4, 4\)"):
            vec.step(np.zeros((4, 4)))
        a = np.zeros(vec.action_space.shape)
        a[1, 2, 3] = np.nan
        with pytest.raises(ValueError, match="copy 1, agent 2: non-finite"):
            vec.step(a)
        with pytest.raises(ValueError, match="a list of 2 seeds"):
            vec.reset(seed=[1, 2, 3])
    finally:
        vec.close()


def test_a_worker_that_dies_is_named_and_close_still_works():
    vec = FormationVectorEnv(2, 2, **KW)
    try:
        vec.reset(seed=0)
        proc = vec._procs[0]
        proc.kill()
        proc.join(5)
        with pytest.raises(RuntimeError, match=r"environment worker 1 \(copies 1-1\) ended"):
            vec.step(np.zeros(vec.action_space.shape))
    finally:
        vec.close()
    assert not proc.is_alive() and vec.closed
