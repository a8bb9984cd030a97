"""One error base (quavmj.errors): every exception class the package defines is a QuavmjError, keeps
the builtin base its callers catch, and is re-exported from ``quavmj.errors``.

The classes are found by importing every module of the package and reading what each defines, not
from a hand list, so a new exception class on a bare builtin base fails here.
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import subprocess
import sys
import warnings

import pytest

import quavmj
import quavmj.controllers
import quavmj.errors as errors
from quavmj.errors import QuavmjError


def _modules() -> list[str]:
    names = []
    # each package's own folder (in a checkout quavmj's __path__ also holds the repository's top level,
    # where controllers/ lives: it installs under quavmj, and is walked as quavmj.controllers)
    for package in (quavmj, quavmj.controllers):
        for info in pkgutil.walk_packages([os.path.dirname(package.__file__)], package.__name__ + "."):
            if info.name.rsplit(".", 1)[-1] != "__main__":  # running it is the CLI
                names.append(info.name)
    return names


def _defined_exceptions() -> dict[str, type[BaseException]]:
    found = {}
    for name in _modules():
        module = importlib.import_module(name)
        for value in vars(module).values():
            if inspect.isclass(value) and issubclass(value, BaseException) and value.__module__ == name:
                found[f"{name}.{value.__qualname__}"] = value
    return found


@pytest.fixture(scope="module")
def defined() -> dict[str, type[BaseException]]:
    return _defined_exceptions()


def test_the_walk_finds_the_known_classes(defined):
    # the walk itself must see into every subpackage (outputs.mcap, controllers, the CLI)
    for where in ("quavmj.config.schema.ConfigError", "quavmj.outputs.mcap.export.ExportError",
                  "quavmj.cli.errors.CliError", "quavmj.simulation.result.RecordingFailed",
                  "quavmj.controllers.graph.GraphCycleWarning", "quavmj.processes.stop_signals.SignalInterrupt"):
        assert where in defined


def test_every_exception_the_package_defines_is_a_quavmj_error(defined):
    # Exempt only by a property: a stop is a KeyboardInterrupt (``except Exception`` must not catch
    # it) and a warning is issued, not raised.
    outside = sorted(where for where, cls in defined.items()
                     if not issubclass(cls, QuavmjError) and issubclass(cls, Exception)
                     and not issubclass(cls, Warning))
    assert outside == []
    stops = [cls for cls in defined.values() if not issubclass(cls, Exception)]
    assert stops and all(issubclass(cls, KeyboardInterrupt) for cls in stops)


def test_every_exception_is_re_exported_from_quavmj_errors(defined):
    raised = {cls.__name__: cls for cls in defined.values() if not issubclass(cls, Warning)}
    assert sorted(raised) == sorted(errors.__all__)
    for name, cls in raised.items():
        assert getattr(errors, name) is cls


def test_the_builtin_bases_callers_catch_are_kept():
    from quavmj.cli.errors import CliError
    from quavmj.config.schema import ConfigError
    from quavmj.outputs.mcap.topics import UnknownProfile
    from quavmj.outputs.rundir.files import OutputDirError, OutputWriteError
    from quavmj.outputs.rundir.lock import RunDirLocked
    from quavmj.outputs.video.render import VideoError
    from quavmj.simulation.result import RecordingFailed

    assert isinstance(ConfigError("a.b", "bad"), ValueError)
    assert isinstance(VideoError("no encoder"), ConfigError)
    assert isinstance(OutputDirError("x"), ValueError) and isinstance(RunDirLocked("x"), ValueError)
    assert isinstance(UnknownProfile("x"), ValueError)
    err = OutputWriteError("out/a.npz", OSError(28, "No space left on device"), needed=2_000_000)
    assert isinstance(err, OSError) and err.errno == 28 and str(err).startswith("cannot write out/a.npz")
    assert isinstance(RecordingFailed("x", None), RuntimeError)
    assert not isinstance(CliError("x"), (ValueError, OSError, RuntimeError))


def test_a_bad_scenario_value_is_caught_as_a_quavmj_error():
    with pytest.raises(QuavmjError, match=r"^duration: "):
        quavmj.run("paper", overrides={"duration": -1.0})


def test_a_cycle_warning_is_still_a_warning_not_an_error():
    from quavmj.controllers.graph import GraphCycleWarning

    assert issubclass(GraphCycleWarning, UserWarning) and not issubclass(GraphCycleWarning, QuavmjError)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(GraphCycleWarning):
            warnings.warn("x", GraphCycleWarning)


def test_importing_quavmj_errors_imports_nothing_heavy():
    code = ("import sys, quavmj.errors; from quavmj.errors import QuavmjError; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'numba', 'mujoco')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60)
    assert out.stdout.strip() == "[]", out.stderr
