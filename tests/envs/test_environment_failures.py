"""Failures of the machine, not of quavmj, are one line saying what to do (issue 38, item 5).

Before: Ray's start-up timeout printed ``internal error … please report it`` (exit 1). The full
disk cases are in tests/outputs/test_full_disk.py. Ray itself is not needed: a stand-in module raises
what Ray 2.x raises when its node does not come up.
"""

from __future__ import annotations

import sys
import types

import pytest

import quavmj.cli

RAY_TIMEOUT = ("The current node timed out during startup. This could happen because some of the raylet failed to "
               "startup or the GCS has become overloaded.")


@pytest.fixture
def ray_that_does_not_start(monkeypatch):
    ray = types.ModuleType("ray")
    ray.is_initialized = lambda: False
    calls = []

    def init(**kwargs):
        calls.append(kwargs)
        raise Exception(RAY_TIMEOUT)  # what ray._private.node raises: a plain Exception

    ray.init, ray.shutdown = init, lambda: calls.append("shutdown")
    monkeypatch.setitem(sys.modules, "ray", ray)
    return calls


@pytest.mark.parametrize("address", [None, "10.0.0.1:6379"], ids=["local", "cluster"])
def test_a_ray_that_does_not_start_is_one_line_saying_what_to_do(address, ray_that_does_not_start, tmp_path, capfd):
    (tmp_path / "s.toml").write_text('duration = 0.1\nseeds = [1]\nmetrics = ["min_margin.att1.min"]\n')
    argv = ["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"), "--backend", "ray", "--quiet"]
    if address:
        argv += ["--address", address]
    code = quavmj.cli.main(argv)
    err = capfd.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "please report it" not in err and "internal error" not in err
    assert err.startswith("quavmj: error: --backend ray: ")
    assert f"Exception: {RAY_TIMEOUT.splitlines()[0]}" in err and err.rstrip().endswith("or use --backend local")
    assert ray_that_does_not_start[-1] == "shutdown"  # whatever part of Ray started is stopped
    from quavmj.outputs.rundir.lock import holder

    assert holder(tmp_path / "out") is None  # and the sweep's directory is not left locked
