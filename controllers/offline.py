"""The controller's pieces run offline over recorded data (studies, tests): the position observer alone."""

from __future__ import annotations

import numpy as np

from quavmj.controllers.observer import DISCRETISATIONS, observe_position, switch_time
from quavmj.controllers.records import FormationState, ObserverRecord
from quavmj.controllers.rows import Z
from quavmj.controllers.signals import N_SIGNALS


def simulate_observer(
    t: np.ndarray,
    y: np.ndarray,
    drive: np.ndarray,
    *,
    gamma=(1.0, 3.0, 1.5),
    kappa: float = 2.0,
    eps0: float = 80.0,
    fixed: bool = False,
    linear: bool = False,
    disc: str = "trap",
    x0: np.ndarray | None = None,
) -> np.ndarray:
    """Run the position observer over recorded data (offline studies and tests).

    Args:
        t: sample times ``(K,)`` (uniform step); y: measurements ``(K, N, 3)``;
        drive: known input b_k ``(K, N, 3)`` held over [t_k, t_{k+1}).
        x0: initial ``(3, N, 3)`` state (default: cold, all zero).

    Returns:
        estimates ``(K, 3, N, 3)``: row k is (x̂₁, x̂₂, x̂₃) at t_k.
    """
    K, n = y.shape[0], y.shape[1]
    h = float(t[1] - t[0])
    schedule = np.stack([np.full(n, float(kappa)), np.full(n, float(eps0)), np.full(n, switch_time(kappa, eps0))])
    O = ObserverRecord(np.broadcast_to(np.asarray(gamma, float), (n, 3)).copy(), schedule, int(fixed), int(linear),
                       1, DISCRETISATIONS[disc], 0)
    S = FormationState.zeros(n)
    x1, x2, x3, y_p, b_p = (S.z[r] for r in (Z.xp1, Z.xp2, Z.xp3, Z.y_p, Z.b_p))
    if x0 is not None:
        x1[:], x2[:], x3[:] = np.asarray(x0, dtype=float)
    signals = np.zeros((n, N_SIGNALS))
    out = np.empty((K, 3, n, 3))
    out[0] = x1, x2, x3
    for k in range(1, K):  # the stage as the controller runs it, fed the previous sample
        y_p[:], b_p[:], S.t_prev[0] = y[k - 1], drive[k - 1], t[k - 1]
        observe_position(False, float(t[k]), y[k], y[k], O, h, S, signals)
        out[k] = x1, x2, x3
    return out


