"""What a run produced (:class:`Result`), and the error of a run whose recording could not be written."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quavmj.config.scenario import Scenario
from quavmj.errors import QuavmjError


class RecordingFailed(QuavmjError, RuntimeError):
    """The recording could not be written (and was removed); the run's other files were written.

    ``result`` is the run's Result, as ``run`` would have returned it.
    """

    def __init__(self, message: str, result: "Result") -> None:
        super().__init__(message)
        self.result = result


@dataclass
class Result:
    """What a run produced.

    Attributes:
        scenario: the resolved scenario.
        status: ``"ok"``, ``"diverged"`` (the state left the plausibility envelope or became
            non-finite: the series stop there) or ``"violated"`` (a constraint was crossed and
            ``safety.strict`` asked for that to be fatal).
        message: one line saying what happened (empty when ok).
        series: the arrays of ``timeseries.npz`` with one row per logged step (``output.log_every``).
        summary: the content of ``summary.json``.
        out_dir: where the files were written, if anywhere.
        events: the arrays of ``timeseries.npz`` with one row per physics step, whatever is
            logged (``transmit_<loop>``: every transmission of every loop).
    """

    scenario: Scenario
    status: str
    message: str
    series: dict[str, np.ndarray]
    summary: dict[str, Any]
    out_dir: Path | None = None
    events: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether the run ended normally (``status == "ok"``, not diverged, violated or interrupted)."""
        return self.status == "ok"


