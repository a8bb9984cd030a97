"""The robustness atlas (``quavmj study robustness``; docs/studies/robustness.md).

One module per job: :mod:`.spec` (the study file), :mod:`.cells` (a cell as a scenario),
:mod:`.metrics` (a run's row), :mod:`.verdicts` (what a run holds: constraints, tracking,
stability), :mod:`.atlas` (running and resuming the study), :mod:`.report` (``robustness.md``
and the figures), :mod:`.findings` (the documentation's findings from a study's results),
:mod:`.scaling` (wall time against workers). Breaking points: :mod:`quavmj.studies.breaking_point`.
"""

from quavmj.studies.robustness.atlas import (
    StudyResult,
    add_cli,
    bisection_cells,
    cmd_study,
    default_study_file,
    grid_cells,
    sessions,
    study,
)

__all__ = ["study", "StudyResult", "grid_cells", "bisection_cells", "add_cli", "cmd_study", "default_study_file",
           "sessions"]
