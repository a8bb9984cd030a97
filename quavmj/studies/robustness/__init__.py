"""The robustness atlas (``quavmj study robustness``; docs/studies/robustness.md).

One module per job: :mod:`.spec` (the study file), :mod:`.cells` (a cell as a scenario),
:mod:`.metrics` (a run's row), :mod:`.verdicts` (what a run holds: constraints, tracking,
stability), :mod:`.breaking_point` (where a verdict stops holding along an axis), :mod:`.atlas`
(running and resuming the study), :mod:`.outcome` (what a call did, the sessions' log),
:mod:`.report` (``robustness.md`` and the figures), :mod:`.findings` (the documentation's findings
from a study's results), :mod:`.scaling` (wall time against workers). The command is
:mod:`quavmj.cli.study`.
"""

from quavmj.studies.robustness.atlas import bisection_cells, default_study_file, grid_cells, study
from quavmj.studies.robustness.outcome import StudyResult, sessions

__all__ = ["study", "StudyResult", "grid_cells", "bisection_cells", "default_study_file", "sessions"]
