"""An honest first run (issue 17, item 2): compiling is announced, timed apart, and not counted.

A fresh compile is made cheaply in-process: the controller's kernel is a new numba dispatcher that
no module names, so the runner cannot import it into a cached loop and compiles the loop (about
10-30 s here) in this process. A subprocess with an empty NUMBA_CACHE_DIR would test the same
split but cost every kernel's compile (minutes on this machine), for no more evidence.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numba
import numpy as np
import pytest
from user_controller import CompiledPD, GainParams, pd_kernel

import quavmj
from quavmj.controllers.interface import Formation
from quavmj.simulation import warmup

PAPER_OFFSETS = np.array([[1.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [2.0, -2.0, 0.0], [-2.0, 2.0, 0.0]])


def _fresh_controller() -> CompiledPD:
    ctrl = CompiledPD(GainParams(), Formation(PAPER_OFFSETS, np.zeros((4, 4)), np.ones(4)))
    ctrl.kernel = numba.njit(pd_kernel.py_func)  # not importable by name: compiled here, not loaded
    return ctrl


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_a_fresh_compile_is_announced_and_kept_out_of_wall_s_and_the_real_time_factor(monkeypatch, capfd):
    """The first run compiles its loop; the second, same loop, does not. Their real-time factors
    agree within a factor of 2 (the issue asks 20 %; two cores shared with other jobs vary more than
    that between 2 s runs, while a compile counted in the stepping would lower it tenfold or more)."""
    monkeypatch.setattr(warmup, "_announced", False)
    ctrl = _fresh_controller()
    first = quavmj.run("paper", overrides={"duration": 2.0}, controller=ctrl).summary
    err = capfd.readouterr().err
    second = quavmj.run("paper", overrides={"duration": 2.0}, controller=ctrl).summary
    assert err.count("quavmj: compiling the step kernels (once; about ") == 1, err
    assert first["compile_s"] > 1.0, first  # a compile happened (the test would prove nothing otherwise)
    assert second["compile_s"] < 0.1 * first["compile_s"], (first, second)
    assert first["wall_s"] < first["compile_s"]
    assert first["real_time_factor"] == pytest.approx(first["sim_s"] / first["wall_s"])
    assert first["real_time_factor"] > 0.5 * second["real_time_factor"], (first, second)
    assert "compiling" not in capfd.readouterr().err  # once per process


def test_a_cached_loop_loads_quietly_and_its_load_is_compile_s(monkeypatch, capfd):
    quavmj.run("paper", overrides={"duration": 0.05})  # compiled or loaded once in this process
    monkeypatch.setattr(warmup, "_announced", False)
    capfd.readouterr()
    summary = quavmj.run("paper", overrides={"duration": 0.05}).summary
    assert "compiling" not in capfd.readouterr().err  # nothing compiled, nothing said
    assert 0 <= summary["compile_s"] < 5.0
    assert list(summary).index("compile_s") == list(summary).index("real_time_factor") + 1


def test_the_display_says_what_happens_after_the_loop(tmp_path):
    out = tmp_path / "run"
    seen: list[tuple[str, bool]] = []
    quavmj.run("paper", overrides={"duration": 0.2}, out_dir=out,
               phase=lambda what: seen.append((what, (out / "timeseries.npz").exists())))
    assert seen == [("writing timeseries.npz …", False)]
    assert (out / "timeseries.npz").exists() and (out / "summary.json").exists()


_LEVELS = """
import numba, quavmj  # either order: {imports}
from numba.core import codegen, config
seen = []
full = codegen.CPUCodegen._pass_builder
def spy(self, **kw):  # the level of each optimisation pass set numba builds (0: its cheap inlining pass)
    seen.append(int(kw.get("opt", config.OPT)))
    return full(self, **kw)
codegen.CPUCodegen._pass_builder = spy
def ours(x):
    return x + 1.0
ours.__module__ = "quavmj.probe"  # a function of quavmj's, to the listener
def theirs(x):
    return x + 2.0
def ours_too(x):
    return x - 1.0
ours_too.__module__ = "quavmj.probe"
inner = numba.njit(ours_too)
def theirs_calls_ours(x):
    return inner(x) * 2.0
for label, fn in (("theirs", numba.njit(theirs)), ("ours", numba.njit(ours)), ("mixed", numba.njit(theirs_calls_ours))):
    seen.clear()
    fn(1.0)
    levels = [v for i, v in enumerate(seen) if v and (i == 0 or v != seen[i - 1])]
    print(label, "/".join(map(str, dict.fromkeys(levels))), int(config.OPT))
import os
print("env", os.environ.get("NUMBA_OPT"))
"""


@pytest.mark.parametrize("env_opt, numba_first", [(None, False), (None, True), ("2", False)])
def test_kernels_compile_at_llvm_o1_and_nothing_else_does(env_opt, numba_first):
    """quavmj's own kernels compile at -O1 (a quarter shorter a first compile, same speed and bits:
    quavmj.numba_opt), any other function at numba's level, and ``import quavmj`` leaves NUMBA_OPT
    unset; a user's own ``NUMBA_OPT`` wins for both. "mixed" is a user's function whose compile
    compiles one of quavmj's inside it: each gets its own level, and the level after is the user's."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_OPT"}
    if env_opt is not None:
        env["NUMBA_OPT"] = env_opt
    imports = "import numba, quavmj" if numba_first else "import quavmj, numba"
    code = _LEVELS.replace("import numba, quavmj  # either order: {imports}", imports)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120,
                          check=True)
    user = 3 if env_opt is None else int(env_opt)
    ours = 1 if env_opt is None else int(env_opt)
    mixed = f"{ours}/{user}" if ours != user else f"{user}"  # the inner (quavmj's) compile ends first
    assert proc.stdout.split("\n")[:4] == [f"theirs {user} {user}", f"ours {ours} {user}", f"mixed {mixed} {user}",
                                            f"env {env_opt}"], proc.stderr


def test_the_level_applies_to_the_testbed_and_the_controllers_kernels():
    """``owns`` picks quavmj's dispatchers by their function's module: the testbed's, the controllers'
    (installed as quavmj.controllers) and the step loop the pipeline generates (its largest compile),
    not a user's."""
    from quavmj import numba_opt
    from quavmj.controllers import observer
    from quavmj.network.connectivity import leader_reaches_all
    from quavmj.simulation import pipeline

    kernels = [v for v in vars(observer).values() if isinstance(v, numba.core.dispatcher.Dispatcher)]
    assert kernels and all(numba_opt.owns(k) for k in kernels)
    assert numba_opt.owns(leader_reaches_all) and numba_opt.installed()
    assert not numba_opt.owns(numba.njit(lambda x: x)) and not numba_opt.owns(pd_kernel)
    from quavmj.controllers.formation import formation_step

    loop = pipeline.compile_plan(formation_step, 2).run_chunk  # generated, not compiled until called
    assert numba_opt.owns(loop), loop.py_func.__module__
