"""What a study call did (:class:`StudyResult`) and the log of every call in a study directory
(``sessions.jsonl``): the study loop (``atlas``) writes them, the report (``report``) reads them.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from quavmj.outputs.rundir.files import write_atomic
from quavmj.studies.robustness.spec import StudySpec

__all__ = ["StudyResult", "log_session", "sessions"]


@dataclass
class StudyResult:
    """What a study call did: the table (one row per cell), the run counts and the rounds."""

    out_dir: Path
    spec: StudySpec
    rows: list[dict]
    runs: int  # distinct scenarios of the study
    executed: int  # run by this call
    rounds: int  # bisection rounds done
    wall_s: float
    workers: int
    interrupted: bool = False
    counts: dict[str, int] = field(default_factory=dict)


def log_session(out: Path, wall: float, executed: int, workers: int, backend: str, interrupted: bool) -> None:
    """Append one invocation of the study to ``out/sessions.jsonl`` (atomically: the file is rewritten)."""
    line = {"finished": time.strftime("%Y-%m-%dT%H:%M:%S"), "wall_s": round(wall, 3), "runs_executed": executed,
            "workers": workers, "backend": backend, "interrupted": interrupted}
    path = out / "sessions.jsonl"
    previous = path.read_text() if path.exists() else ""
    write_atomic(path, previous + json.dumps(line) + "\n")


def sessions(out: Path) -> list[dict]:
    """Every invocation of the study in ``out`` (``sessions.jsonl``)."""
    path = Path(out) / "sessions.jsonl"
    if not path.exists():
        return []
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
