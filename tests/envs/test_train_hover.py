"""The training example (issue 40): stable-baselines3 PPO on quavmj/Hover-v0 with attitude actions learns.
Slow, and needs the rl-train extra (torch, stable-baselines3); skips, saying so, without it."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip("gymnasium", reason="the environments need the rl extra: pip install -e '.[rl]'")
pytest.importorskip("stable_baselines3", reason="the training example needs the rl-train extra")
pytest.importorskip("torch", reason="the training example needs the rl-train extra")

pytestmark = pytest.mark.slow

#: Samples trained on (each agent's step is one: 4 per environment step) and the evaluation episodes.
SAMPLES, EPISODES = 120_000, 5


def _script():
    path = Path(__file__).resolve().parents[2] / "experiments" / "train_hover.py"
    spec = importlib.util.spec_from_file_location("train_hover", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_ppo_beats_random_actions_by_a_margin():
    """After SAMPLES samples the deterministic policy's mean return per agent over EPISODES unseen seeds
    exceeds random actions' by >= 50 % of |random| (measured at 120 k samples: the random policy's episodes
    end after ~1.6 s at a return ~ -540 (run of 2026-12-25), the policy's fly the 3 s)."""
    tr = _script()
    model, norm, _, _ = tr.train(minutes=30.0, seed=1, eval_every=10**9, samples=SAMPLES)
    trained = tr.mean_return(tr.policy_act(model, norm), EPISODES, tr.ENV_KWARGS)
    random = tr.random_baseline(EPISODES, tr.ENV_KWARGS)
    assert trained["mean_return"] >= random["mean_return"] + 0.5 * abs(random["mean_return"]), (trained, random)
    assert trained["mean_length_s"] > random["mean_length_s"]
