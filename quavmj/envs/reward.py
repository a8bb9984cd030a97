"""The environments' reward, in one function, with the weights a user sets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RewardWeights", "reward"]


@dataclass(frozen=True)
class RewardWeights:
    """Weights of :func:`reward`'s terms (all ≥ 0; 0 drops a term)."""

    tracking: float = 1.0  # per m² of position error from the formation reference
    distance: float = 0.0  # per m of position error, |e_p| (a slope that does not vanish at the reference)
    velocity: float = 0.1  # per (m/s)² of velocity error from the leader's
    margin: float = 10.0  # per unit of constraint violation (−margin where a margin is < 0, summed over groups)
    effort: float = 0.01  # per unit of squared normalised action (4 numbers in [−1, 1])
    alive: float = 0.0  # per step not terminated
    termination: float = 10.0  # once, on the step that terminates (violation, divergence, collision)

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"reward.{name}: must be a finite number >= 0, got {value!r}")


def reward(pos_err: np.ndarray, vel_err: np.ndarray, margins: np.ndarray, action: np.ndarray, terminated: bool,
           w: RewardWeights) -> np.ndarray:
    """Per agent ``(N,)``: ``alive − tracking·|e_p|² − distance·|e_p| − velocity·|e_v|²
    − margin·Σ_g max(0, −m_g) − effort·|a|² − termination·[terminated]``.

    pos_err, vel_err ``(N, 3)``; margins ``(N, 4)`` (observation's ``margins`` block: position m,
    velocity m/s, attitude rad, rate rad/s); action ``(N, 4)`` the clipped normalised action.
    """
    sq = np.einsum("ij,ij->i", pos_err, pos_err)
    r = (w.alive - w.tracking * sq
         - w.velocity * np.einsum("ij,ij->i", vel_err, vel_err)
         + w.margin * np.minimum(margins, 0.0).sum(axis=1)
         - w.effort * np.einsum("ij,ij->i", action, action))
    if w.distance:
        r = r - w.distance * np.sqrt(sq)
    if terminated:
        r = r - w.termination
    if not np.isfinite(r).all():  # a diverged state's last reward (checked first: the conversion costs 10 µs)
        r = np.nan_to_num(r, nan=-1e6, posinf=-1e6, neginf=-1e6)
    return r
