"""Reinforcement-learning environments of the formation (the optional extra ``quavmj[rl]``).

``import quavmj.envs`` registers ``quavmj/Formation-v0`` (the paper scenario) and ``quavmj/Hover-v0``
(the hover scenario) with gymnasium, so that ``gymnasium.make("quavmj/Formation-v0")`` works; any
scenario: ``gymnasium.make("quavmj/Formation-v0", scenario="my.toml")``. Documented in docs/environments.md.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as err:  # pragma: no cover - exercised without the extra
    raise ImportError("quavmj.envs needs gymnasium and pettingzoo: pip install 'quavmj[rl]'") from err

from quavmj.envs.episode import EnvConfig
from quavmj.envs.formation_env import FormationEnv
from quavmj.envs.reward import RewardWeights, reward
from quavmj.envs.vector import FormationVectorEnv

__all__ = ["FormationEnv", "FormationVectorEnv", "FormationParallelEnv", "EnvConfig", "RewardWeights", "reward",
           "register", "parallel_env"]

#: The registered ids and their default keyword arguments.
#: Both draw their initial errors and disturbance phases from the reset's seed (``reset_ranges=True``).
ENV_IDS = {"quavmj/Formation-v0": {"scenario": "paper", "reset_ranges": True},
           "quavmj/Hover-v0": {"scenario": "hover", "reset_ranges": True}}


def register() -> None:
    """Register :data:`ENV_IDS` with gymnasium (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="quavmj.envs.formation_env:FormationEnv", kwargs=dict(kwargs))


def parallel_env(**kwargs):
    """A :class:`~quavmj.envs.parallel.FormationParallelEnv` (PettingZoo's ``parallel_env`` convention)."""
    from quavmj.envs.parallel import FormationParallelEnv

    return FormationParallelEnv(**kwargs)


def __getattr__(name: str):
    if name == "FormationParallelEnv":  # pettingzoo is imported only when asked for
        from quavmj.envs.parallel import FormationParallelEnv

        return FormationParallelEnv
    raise AttributeError(name)


register()
