"""Make every Python process of a mutation run import quavmj from the mutated copy.

``tools/mutation/run.py`` puts this folder first on ``PYTHONPATH`` and names the copy in
``QUAVMJ_MUTATION_ROOT``; Python imports ``sitecustomize`` at start-up, so pytest *and* the
processes tests start (``python -m quavmj.cli``, ``python -c ...``) see the copy. Why a finder and
not ``PYTHONPATH`` alone: the repository's layout is not the installed one (``controllers/`` is
``quavmj.controllers``), and the editable install maps the names to the checkout, which a
mutation run must not touch. Without the variable this module does nothing.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

_ROOT = os.environ.get("QUAVMJ_MUTATION_ROOT")


class _CopyFinder:
    """Finds the four installed packages in the copy; their submodules follow from ``__path__``."""

    def __init__(self, root: Path) -> None:
        self.mapping = {"quavmj": root / "quavmj", "quavmj.controllers": root / "controllers",
                        "quavmj.assets": root / "assets", "quavmj.experiments": root / "experiments"}

    def find_spec(self, fullname: str, path=None, target=None):
        folder = self.mapping.get(fullname)
        if folder is None:
            return None
        return importlib.util.spec_from_file_location(fullname, folder / "__init__.py",
                                                      submodule_search_locations=[str(folder)])


if _ROOT:
    sys.meta_path.insert(0, _CopyFinder(Path(_ROOT).resolve()))
