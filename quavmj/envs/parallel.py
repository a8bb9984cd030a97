"""``FormationParallelEnv``: the formation as a PettingZoo ParallelEnv, one agent per quadrotor."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from quavmj.envs.formation_env import FormationEnv
from quavmj.envs.reward import RewardWeights

__all__ = ["FormationParallelEnv"]


class FormationParallelEnv(ParallelEnv):
    """Agents ``"quad_0" … "quad_{N-1}"``; each observes its row of the observation and commands its row
    of the action of :class:`~quavmj.envs.formation_env.FormationEnv` (the same spaces per agent, the
    same arguments), and is rewarded by its own term of :func:`quavmj.envs.reward.reward`. A
    termination (constraint, divergence, collision) or the truncation at ``duration`` ends the episode
    for every agent: the formation is one physical system."""

    metadata = {"render_modes": ["rgb_array"], "name": "quavmj_formation_v0", "render_fps": 30}

    def __init__(self, scenario: Any = "paper", overrides: dict | None = None, control_period: float = 0.01,
                 reward_weights: RewardWeights | dict | None = None, terminate_on_violation: bool = True,
                 collision_distance: float | None = None, action_units: str = "normalised",
                 render_mode: str | None = None, width: int = 640, height: int = 480, camera: str = "formation",
                 action_type: str | None = None, reset_ranges=None, randomize: dict | None = None) -> None:

        self._env = FormationEnv(scenario, overrides, control_period, reward_weights, terminate_on_violation,
                                 collision_distance, action_units, render_mode, width, height, camera,
                                 action_type, reset_ranges, randomize)
        ep = self._env.episode
        self.render_mode = render_mode
        self.possible_agents = [f"quad_{i}" for i in range(ep.n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._obs_spaces = {a: spaces.Box(-ep.high[i], ep.high[i], dtype=np.float64)
                            for a, i in self._index.items()}
        self._act_spaces = {a: spaces.Box(ep.actions.low[i], ep.actions.high[i], dtype=np.float64)
                            for a, i in self._index.items()}

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Box:
        """Agent ``agent``'s observation space, the same object at every call (as PettingZoo asks)."""
        return self._obs_spaces[agent]

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Box:
        """Agent ``agent``'s action space, the same object at every call."""
        return self._act_spaces[agent]

    def _split(self, info: dict) -> dict[str, dict]:
        out = {}
        for a, i in self._index.items():
            out[a] = {k: (v[i] if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == len(self._index) else v)
                      for k, v in info.items()}
        return out

    def reset(self, seed: int | None = None, options: dict | None = None):
        """PettingZoo's reset: every agent back; observations and infos by agent name."""
        obs, info = self._env.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        return {a: obs[i] for a, i in self._index.items()}, self._split(info)

    def step(self, actions: dict[str, np.ndarray]):
        """PettingZoo's step: one action ``(4,)`` per live agent (ValueError naming a missing, unknown or
        misshaped one); the episode ends for all agents at once."""
        if not self.agents:
            raise RuntimeError("step() after the episode ended: call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions: no action for agent {missing[0]}")
        unknown = [a for a in actions if a not in self._index]
        if unknown:
            raise ValueError(f"actions: unknown agent {unknown[0]!r} (agents are {self.possible_agents[0]} … "
                             f"{self.possible_agents[-1]})")
        stacked = []
        for a in self.possible_agents:
            x = np.asarray(actions[a], dtype=np.float64)
            if x.shape != (4,):
                raise ValueError(f"actions: agent {a}: expected shape (4,), got {x.shape}")
            if not np.isfinite(x).all():
                raise ValueError(f"actions: agent {a}: non-finite value {x.tolist()}")
            stacked.append(x)
        out = self._env.episode.step(np.stack(stacked))
        obs = {a: out.obs[i] for a, i in self._index.items()}
        rewards = {a: float(out.rewards[i]) for a, i in self._index.items()}
        terms = {a: out.terminated for a in self.possible_agents}
        truncs = {a: out.truncated for a in self.possible_agents}
        infos = self._split(out.info)
        if out.terminated or out.truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def render(self):
        """The whole formation's frame (the single-agent env's)."""
        return self._env.render()

    def close(self):
        """Free the renderer."""
        self._env.close()

    def state(self) -> np.ndarray:
        """Every agent's observation, flattened (the global state)."""
        w = self._env.episode
        obs, _ = w._observe(w.k)
        return obs.reshape(-1)
