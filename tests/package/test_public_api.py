"""The public API (``quavmj.__all__``): what a script writes resolves to the real objects, the docstring
names each, and ``import quavmj`` stays light (no numpy, numba or mujoco) and leaves NUMBA_OPT alone."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

import quavmj


def test_every_public_name_resolves_to_the_object_its_module_defines():
    from quavmj import errors
    from quavmj.config.scenario import Scenario, load_scenario
    from quavmj.controllers.interface import Controller
    from quavmj.simulation.result import Result
    from quavmj.simulation.runner import run
    from quavmj.studies.robustness import study
    from quavmj.studies.sweep.runner import sweep

    expected = {"Scenario": Scenario, "load_scenario": load_scenario, "run": run, "Result": Result,
                "sweep": sweep, "study": study, "Controller": Controller, "errors": errors,
                "__version__": quavmj.__version__}
    assert sorted(quavmj.__all__) == sorted(expected)
    for name, obj in expected.items():
        assert getattr(quavmj, name) is obj, name
    namespace: dict = {}
    exec("from quavmj import *", namespace)
    assert set(quavmj.__all__) <= set(namespace)


def test_the_docstring_names_every_public_name():
    named = set(re.findall(r":(?:func|class|mod):`(\w+)`", quavmj.__doc__))
    assert named == set(quavmj.__all__) - {"__version__"}


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'runn'"):
        quavmj.runn  # noqa: B018


def test_import_quavmj_is_light_and_leaves_numba_opt_alone():
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_OPT"}
    code = ("import os, sys, quavmj; "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'numba', 'mujoco', 'llvmlite'})); "
            "print(os.environ.get('NUMBA_OPT'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True, timeout=60)
    assert out.stdout.split("\n")[:2] == ["[]", "None"], out.stderr
