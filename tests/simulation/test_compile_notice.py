"""The compile notice comes before the first compile, wherever it happens (a controller's ``reset``
compiling its kernel while the run is prepared included), and ``compile_s`` counts every compile
of the run, not only the loop's."""

from __future__ import annotations

import time

import numba
import numpy as np
import pytest

import quavmj
from quavmj.simulation import warmup

NOTICE = "quavmj: compiling the step kernels (once; about "


class CompilesInReset:
    """A Python controller (hover thrust, no torque) whose reset compiles a fresh numba function:
    what the paper's controller does with its kernel on a cold cache, in a fraction of a second."""

    kernel, kernel_args, loops, period = None, (), (), None

    def __init__(self, capfd, n: int = 4):
        self.n, self.capfd = n, capfd
        self.signals, self.signal_layout = np.zeros((n, 0)), {}
        self.transmitted = np.zeros((n, 0))
        self.seen_before_compile = self.seen_after_compile = None
        self.reset_compile_s = 0.0

    def reset(self, t, obs, airframe, h):
        self.m, self.g = airframe.mass, airframe.gravity
        self.seen_before_compile = self.capfd.readouterr().err
        fresh = numba.njit(lambda x: x * 2.0 + 1.0)  # a new dispatcher: nothing cached to load
        start = time.perf_counter()
        fresh(1.0)
        self.reset_compile_s = time.perf_counter() - start
        self.seen_after_compile = self.capfd.readouterr().err

    def step(self, k, t, obs, thrust, torque):
        thrust[:] = self.m * self.g
        torque[:] = 0.0


def test_the_notice_comes_before_a_compile_in_reset_and_compile_s_counts_it(monkeypatch, capfd):
    quavmj.run("paper", overrides={"duration": 0.05}, controller=CompilesInReset(capfd))  # the loop: cached
    monkeypatch.setattr(warmup, "_announced", False)
    capfd.readouterr()
    ctrl = CompilesInReset(capfd)
    summary = quavmj.run("paper", overrides={"duration": 0.05}, controller=ctrl).summary
    assert NOTICE not in ctrl.seen_before_compile
    assert NOTICE in ctrl.seen_after_compile  # printed as the compile started, inside reset
    assert ctrl.reset_compile_s > 0.01
    assert summary["compile_s"] >= 0.9 * ctrl.reset_compile_s, (summary["compile_s"], ctrl.reset_compile_s)


class _Ev:
    data = None


def test_nested_compiles_are_counted_once(monkeypatch):
    """A kernel compiling the kernels it calls nests compile events: the outer interval counts."""
    monkeypatch.setattr(warmup, "_announced", True)  # no line from this test
    notice = warmup._Notice(None)
    notice.on_start(_Ev())
    time.sleep(0.05)
    notice.on_start(_Ev())
    time.sleep(0.05)
    notice.on_end(_Ev())
    time.sleep(0.05)
    notice.on_end(_Ev())
    assert notice.compiled
    assert notice.seconds == pytest.approx(0.15, abs=0.04)
    notice.on_start(_Ev())
    time.sleep(0.02)
    notice.on_end(_Ev())
    assert notice.seconds == pytest.approx(0.17, abs=0.05)


def test_an_environment_reset_compiles_under_the_notice(monkeypatch):
    """The environment's first reset compiles its span: the notice is installed around it."""
    pytest.importorskip("gymnasium")
    import contextlib

    from quavmj.envs import episode
    from quavmj.simulation import pipeline

    inside = {"now": False, "span_built_inside": None}

    @contextlib.contextmanager
    def announce(stream=None):
        inside["now"] = True
        try:
            yield None
        finally:
            inside["now"] = False

    real = pipeline.compile_span

    def compile_span(*a, **k):
        inside["span_built_inside"] = inside["now"]
        return real(*a, **k)

    monkeypatch.setattr(episode.warmup, "announce", announce)
    monkeypatch.setattr(episode.pipeline, "compile_span", compile_span)
    from quavmj.envs import FormationEnv

    env = FormationEnv("paper", overrides={"duration": 0.1})
    env.reset(seed=0)
    env.close()
    assert inside["span_built_inside"] is True
