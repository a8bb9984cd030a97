"""``FormationEnv``: the whole formation as one gymnasium environment (one policy commands every agent)."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from quavmj.config.schema import ConfigError
from quavmj.envs.episode import EnvConfig, Episode
from quavmj.envs.randomize import ResetRanges
from quavmj.envs.reward import RewardWeights

__all__ = ["FormationEnv"]


class FormationEnv(gymnasium.Env):
    """A scenario's formation driven by a policy (docs/environments.md).

    Observation ``(N, D)`` and action ``(N, 4)`` Boxes of float64 (``quavmj.envs.spaces``); the reward
    is the agents' mean of :func:`quavmj.envs.reward.reward`; ``terminated`` on a constraint
    violation, a divergence (the plausibility envelope) or a collision, ``info["termination"]`` says
    which; ``truncated`` at the scenario's ``duration``.

    Args:
        scenario: a built-in name (``"paper"``, ``"hover"``), a TOML path, a table or a Scenario: it fixes
            the airframe, disturbances, constraints, sensors, network and duration.
        overrides: ``{"key.path": value}`` as ``quavmj run --set``.
        control_period: seconds per ``step`` (the action is held over its physics steps).
        reward_weights: :class:`~quavmj.envs.reward.RewardWeights` (or a dict of its fields).
        terminate_on_violation, collision_distance, action_units: see :class:`~quavmj.envs.episode.EnvConfig`.
        action_type: ``None`` (today's), ``"wrench"``, ``"rotors"``, ``"attitude"``, ``"velocity"``
            (:mod:`quavmj.envs.actions.types`).
        reset_ranges: what ``reset(seed=s)`` draws: ``True`` (the defaults of
            :class:`~quavmj.envs.randomize.ResetRanges`, as the registered ids have it), a dict of its
            fields, a ResetRanges, or ``None``/``False`` (the scenario's own initial state).
        randomize: ``{name: (low, high)}``, the domain randomisation of :mod:`quavmj.envs.randomize`.
        render_mode: ``None`` or ``"rgb_array"`` (frames of ``quavmj.outputs.video.render``).
        width, height, camera: the frames' size and camera (``"formation"``, ``"top"``, ``"agent:<i>"``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scenario: Any = "paper", overrides: dict | None = None, control_period: float = 0.01,
                 reward_weights: RewardWeights | dict | None = None, terminate_on_violation: bool = True,
                 collision_distance: float | None = None, action_units: str = "normalised",
                 render_mode: str | None = None, width: int = 640, height: int = 480, camera: str = "formation",
                 action_type: str | None = None, reset_ranges: bool | dict | ResetRanges | None = None,
                 randomize: dict | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: must be None or 'rgb_array', got {render_mode!r}")
        weights = RewardWeights(**reward_weights) if isinstance(reward_weights, dict) else (reward_weights or RewardWeights())
        config = EnvConfig(control_period, weights, terminate_on_violation, collision_distance, action_units,
                           action_type, reset_ranges_of(reset_ranges), randomize)
        self.episode = Episode(scenario, overrides, config)
        ep = self.episode
        self.observation_space = spaces.Box(-ep.high, ep.high, dtype=np.float64)
        self.action_space = spaces.Box(ep.actions.low, ep.actions.high, dtype=np.float64)
        self.render_mode = render_mode
        self._frames = None
        self._video = (width, height, camera)
        if render_mode is not None:  # fail now, not at the first frame: size and camera are checked here
            from quavmj.outputs.video.render import check_view

            check_view(ep.base, width, height, camera)
        self._seeded = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """gymnasium's reset: ``seed`` fixes the episode; a later reset without one draws a new seed from
        ``np_random``, so a seeded sequence of episodes is reproducible."""
        super().reset(seed=seed)
        if seed is None and self._seeded:  # a new episode: a new seed, drawn reproducibly
            seed = int(self.np_random.integers(0, 2**31 - 1))
        self._seeded = True
        obs, info = self.episode.reset(seed)
        return obs, info

    def step(self, action):
        """gymnasium's step; the reward is the mean of the agents' rewards (the per-agent ones are the
        PettingZoo env's)."""
        out = self.episode.step(action)
        return out.obs, float(out.rewards.mean()), out.terminated, out.truncated, out.info

    def render(self):
        """The current frame, an RGB array with the run's overlay; None (and a warning) without ``render_mode``."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() without render_mode: make the env with render_mode='rgb_array'")
            return None
        if self._frames is None:
            from quavmj.outputs.video.render import FrameRenderer

            width, height, camera = self._video
            self._frames = FrameRenderer(self.episode.base, width, height, camera)
        from quavmj.outputs.video.overlay import draw_overlay, overlay_lines

        ep = self.episode
        w, k = ep.run.w, ep.k
        t = k * ep.sc.physics.timestep
        frame = self._frames.frame(w.pos, w.quat, w.leader_pos[k], w.offsets, t=t)
        return draw_overlay(frame, overlay_lines(ep.sc.name, t, w.pos, w.leader_pos[k] + w.offsets))

    def close(self):
        """Free the renderer's GL context, if a frame was drawn."""
        if self._frames is not None:
            self._frames.close()
            self._frames = None

    # for a controller used as a policy (tests/envs/test_envs.py: the runner's trajectory, bit for bit)
    def controller_observation(self):
        """The controller protocol's Observation of the current step (``quavmj.controllers.interface``)."""
        return self.episode.controller_observation()

    def airframe(self):
        """The controller protocol's Airframe of this episode."""
        return self.episode.airframe()


def reset_ranges_of(value) -> ResetRanges | None:
    """``reset_ranges=`` as a ResetRanges or None (see :class:`FormationEnv`)."""
    if value is None or value is False:
        return None
    if value is True:
        return ResetRanges()
    if isinstance(value, dict):
        from dataclasses import fields


        known = {f.name for f in fields(ResetRanges)}
        unknown = [k for k in value if k not in known]
        if unknown:
            raise ConfigError(f"reset_ranges.{unknown[0]}", f"unknown (known: {', '.join(sorted(known))})")
        return ResetRanges(**value)
    return value
