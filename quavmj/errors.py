"""The exceptions quavmj raises, under one base: ``except quavmj.errors.QuavmjError`` catches them all.

Modelled on Gymnasium's ``gymnasium.error``: one base class, and every exception of the package
beneath it. Each keeps the builtin base it had as a second parent, so code that catches
``ValueError`` (a bad scenario value), ``OSError`` (a write that failed) or ``RuntimeError`` still
does.

Why the classes stay in their modules and are re-exported lazily here: this module imports nothing
from quavmj (the modules that raise import :class:`QuavmjError` from it, never the other way at
import time), and ``import quavmj.errors`` stays as cheap as ``import quavmj`` (no numpy, numba or
mujoco); a name of :data:`__all__` is imported from its defining module on first access.

Deliberately not beneath :class:`QuavmjError`:

* :class:`~quavmj.processes.stop_signals.SignalInterrupt` is a ``KeyboardInterrupt`` (a stop signal is not an
  error, and ``except Exception`` must not swallow it); it is re-exported here all the same.
* ``GraphCycleWarning`` (``quavmj.controllers.graph``) is a ``UserWarning``, issued, never raised.
"""

from __future__ import annotations

import importlib

__all__ = [
    "QuavmjError",
    "ConfigError",  # noqa: F822 (resolved by __getattr__)
    "OutputDirError",  # noqa: F822 (resolved by __getattr__)
    "OutputWriteError",  # noqa: F822 (resolved by __getattr__)
    "RunDirLocked",  # noqa: F822 (resolved by __getattr__)
    "VideoError",  # noqa: F822 (resolved by __getattr__)
    "ExportError",  # noqa: F822 (resolved by __getattr__)
    "UnknownProfile",  # noqa: F822 (resolved by __getattr__)
    "UnsafeCacheDir",  # noqa: F822 (resolved by __getattr__)
    "RecordingFailed",  # noqa: F822 (resolved by __getattr__)
    "CliError",  # noqa: F822 (resolved by __getattr__)
    "SignalInterrupt",  # noqa: F822 (resolved by __getattr__)
]


class QuavmjError(Exception):
    """Base of every exception quavmj raises; ``str(err)`` is one line a user can act on."""


#: Where each re-exported class is defined (imported from there on first access).
_DEFINED_IN = {
    "ConfigError": "quavmj.config.schema",
    "OutputDirError": "quavmj.outputs.rundir.files",
    "OutputWriteError": "quavmj.outputs.rundir.files",
    "RunDirLocked": "quavmj.outputs.rundir.lock",
    "VideoError": "quavmj.outputs.video.render",
    "ExportError": "quavmj.outputs.mcap.export",
    "UnknownProfile": "quavmj.outputs.mcap.topics",
    "UnsafeCacheDir": "quavmj.cache",
    "RecordingFailed": "quavmj.simulation.result",
    "CliError": "quavmj.cli.errors",
    "SignalInterrupt": "quavmj.processes.stop_signals",
}


def __getattr__(name: str):
    module = _DEFINED_IN.get(name)
    if module is None:
        raise AttributeError(f"module 'quavmj.errors' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # resolved once
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
