"""The trigger both compiled baselines (PID, SE(3)) use on their two loops: the ``trigger`` /
``threshold`` parameters, the loops' :class:`TriggerRecord`, and the columns of
``trigger.trigger_stage`` that end both signal layouts."""

from __future__ import annotations

import numpy as np

from quavmj.controllers.records import TriggerRecord
from quavmj.controllers.trigger import MODE_FIXED, MODE_TIME

__all__ = ["TRIGGERS", "TRIGGER_SIGNALS", "trigger_columns", "TwoLoopTrigger"]

#: The baselines' ``trigger`` choices: every call transmits, or when ‖ω − u‖₂ ≥ threshold.
TRIGGERS = {"time": MODE_TIME, "fixed": MODE_FIXED}

#: The columns of ``trigger.trigger_stage`` for the position ("p") and attitude ("att") loop, the
#: end of both baselines' signal layouts: transmitted (0/1), ‖ω − u‖₂, the threshold, the count.
TRIGGER_SIGNALS = (
    ("trigger_p", 1), ("trig_err_p", 1), ("trig_thr_p", 1), ("count_p", 1),
    ("trigger_att", 1), ("trig_err_att", 1), ("trig_thr_att", 1), ("count_att", 1),
)


def trigger_columns(layout: dict[str, slice], loop: str) -> tuple[int, int, int, int]:
    """The (trigger, trig_err, trig_thr, count) columns of ``loop`` in a layout holding
    :data:`TRIGGER_SIGNALS` (the kernel's compile-time constants)."""
    return tuple(layout[f"{name}_{loop}"].start for name in ("trigger", "trig_err", "trig_thr", "count"))


class TwoLoopTrigger:
    """A baseline ``Params`` mixin: ``trigger`` (a key of :data:`TRIGGERS`) and ``threshold``
    (one value for both loops or a (position, attitude) pair) to the loops' trigger records.
    The dataclass declares (and validates) both fields."""

    def thresholds(self) -> tuple[float, float]:
        """(position loop, attitude loop) thresholds, in the units of what each loop transmits."""
        t = self.threshold
        if isinstance(t, (tuple, list, np.ndarray)):
            return float(t[0]), float(t[1])
        return float(t), float(t)

    def trigger_records(self, n: int) -> tuple[TriggerRecord, TriggerRecord]:
        """The position and attitude loops' :class:`TriggerRecord` for ``n`` agents (the AETM
        rows χ, σ₁, σ₂, α are unused by "time" and "fixed": zeros, σ₂ = 1)."""
        mode = TRIGGERS[self.trigger]

        def record(threshold: float) -> TriggerRecord:
            z = np.zeros(n)
            return TriggerRecord.of(mode=mode, chi=z.copy(), sigma1=z.copy(), sigma2=np.ones(n),
                                    alpha=z.copy(), threshold=np.full(n, threshold))

        return tuple(record(thr) for thr in self.thresholds())
