"""Progress bars on a terminal's stderr (nothing when quiet or when stderr is not a TTY)."""

from __future__ import annotations

import sys
from typing import Callable


class Progress:
    """A tqdm bar on a terminal (nothing when quiet or when stderr is not a TTY) that can also say
    what happens after the loop (``phase``), where the bar would otherwise sit still."""

    def __init__(self, total: int, quiet: bool, desc: str):
        self.desc = desc
        self.bar = None
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="step", unit_scale=True, leave=False, dynamic_ncols=True)
        self.tick = self.bar.update if self.bar is not None else None
        self.phase = self._phase if self.bar is not None else None

    def _phase(self, what: str) -> None:
        self.bar.set_description_str(f"{self.desc}: {what}")
        self.bar.refresh()

    def close(self) -> None:
        """Remove the bar (a no-op when none is shown)."""
        if self.bar is not None:
            self.bar.close()


def progress_bar(total: int, quiet: bool, desc: str) -> tuple[Callable[[int], None] | None, Callable[[], None]]:
    """``(tick, close)`` of a :class:`Progress` (reproduce and sweep)."""
    shown = Progress(total, quiet, desc)
    return shown.tick, shown.close


