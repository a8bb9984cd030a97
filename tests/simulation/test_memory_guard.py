"""The memory guard covers every buffer a run allocates and every limit the process runs under
(issue 38, item 2).

Before: ``network.neighbours.latency = 1e6`` ended in ``internal error: MemoryError: Unable to
allocate 179. GiB`` (the delay lines were not in the estimate), and the estimate was compared with
``MemAvailable`` only, so under ``ulimit -v`` or a cgroup's ``memory.max`` a run that could not fit
was accepted.
"""

from __future__ import annotations

import errno
import mmap
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import quavmj.cli
from quavmj.config.scenario import load_scenario
from quavmj.simulation import memory, run_budget

SHORT = ["--quiet", "--duration", "0.3"]


def _cli(argv: list[str], capfd) -> tuple[int, str]:
    code = quavmj.cli.main(argv)
    return code, capfd.readouterr().err


@pytest.mark.parametrize(("sets", "key"), [
    (["network.enabled=true", "network.neighbours.latency=1e6"], "network.neighbours.latency"),
    (["network.command_link=radio", "network.commands.latency=1e6"], "network.commands.latency"),
    (["sensors.enabled=true", "sensors.mocap.latency=1e6"], "sensors.mocap.latency"),
], ids=["neighbour-delay-line", "command-delay-line", "mocap-latency-ring"])
def test_a_huge_delay_line_is_refused_naming_its_key(sets, key, tmp_path, capfd):
    out = tmp_path / "run"
    code, err = _cli(["run", "--out", str(out), *SHORT, *[a for s in sets for a in ("--set", s)]], capfd)
    assert code == 2, err
    assert err.startswith(f"quavmj: error: {key}: this run needs about ") and err.count("\n") == 1
    assert f"for the buffers {key} sizes" in err and f"a shorter {key}" in err
    assert "internal error" not in err and not out.exists()


def _array_bytes(obj, seen: set[int]) -> int:
    if isinstance(obj, np.ndarray):
        base = obj if obj.base is None else obj.base
        if id(base) in seen:
            return 0
        seen.add(id(base))
        return obj.nbytes
    if isinstance(obj, tuple):
        return sum(_array_bytes(x, seen) for x in obj)
    return 0


def _prepared_state_bytes(overrides: dict) -> tuple[dict, run_budget.Budget, dict]:
    from quavmj.simulation import controller_binding as binding
    from quavmj.simulation.prepared import prepare

    sc = load_scenario("paper", {"duration": 0.2, **overrides})
    r = prepare(sc, None, None)
    ch = getattr(r.controller, "neighbour_channel", None)
    budget = run_budget.estimate(sc, int(r.controller.signals.shape[1]), len(binding.loops(r.controller)),
                                 0 if ch is None else len(ch.indices), r.w.control_every)
    names = {"network.neighbours.latency": "NeighbourState", "network.commands.latency": "CommandState",
             "sensors.mocap.latency": "SensorState"}
    states = {type(s).__name__: s for s in r.states}
    return states, budget, names


@pytest.mark.parametrize(("sets", "key"), [
    ({"network.enabled": True, "network.neighbours.latency": 3.0, "network.neighbours.jitter": 0.5,
      "network.neighbours.jitter_dist": "uniform"}, "network.neighbours.latency"),
    ({"network.command_link": "radio", "network.commands.latency": 3.0}, "network.commands.latency"),
    ({"sensors.enabled": True, "sensors.mocap.latency": 3.0}, "sensors.mocap.latency"),
], ids=["neighbours", "commands", "sensors"])
def test_each_stages_estimate_matches_the_arrays_it_holds(sets, key):
    states, budget, names = _prepared_state_bytes(sets)
    held = _array_bytes(tuple(states[names[key]]), set())
    part = dict(budget.parts)[key]
    # the part counts the stage's logs twice (the series copied from them when the files are written)
    assert held <= part <= 1.2 * held + 1e5, (held, part)
    assert budget.largest()[0] == key


def test_the_default_run_has_no_extra_parts():
    sc = load_scenario("paper")
    assert run_budget.estimate(sc, 20, 2).parts == ()
    assert run_budget.estimate(load_scenario("paper", {"output.record": True}), 20, 2).parts[0][0] == "output.record"


# -- the limits -----------------------------------------------------------------------------


def test_the_address_space_limit_is_a_limit(monkeypatch):
    monkeypatch.delenv(run_budget.LIMIT_ENV, raising=False)
    monkeypatch.setattr(run_budget, "cgroup_room", lambda: None)
    vm = run_budget._vm_size()
    assert vm > 0
    monkeypatch.setattr(resource, "getrlimit", lambda what: (vm + (1 << 20), resource.RLIM_INFINITY)
                        if what == resource.RLIMIT_AS else (resource.RLIM_INFINITY,) * 2)
    room, what = run_budget.memory_limit()
    assert what == "what the address-space limit (ulimit -v) leaves"
    assert 0 < room <= 1 << 20


def test_a_run_that_does_not_fit_under_ulimit_v_is_refused(tmp_path):
    """``duration = 2e4`` needs ~17 GB: more than 6 GiB of address space, less than this machine's memory."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (6 << 30, 6 << 30))

    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "quavmj.cli", "run", "--quiet", "--duration", "2e4", "--out",
                           str(out)], preexec_fn=limit, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("quavmj: error: duration: this run needs about 17.26 GB of memory")
    assert "more than what the address-space limit (ulimit -v) leaves" in proc.stderr
    assert proc.stderr.count("\n") == 1 and not out.exists()


def _cgroup_tree(tmp_path: Path, version: str, limit: str, usage: int) -> tuple[Path, Path]:
    root = tmp_path / "cg"
    me = tmp_path / "self_cgroup"
    if version == "v2":
        (root / "user.slice" / "job").mkdir(parents=True)
        (root / "cgroup.controllers").write_text("memory\n")
        (root / "user.slice" / "memory.max").write_text(f"{limit}\n")
        (root / "user.slice" / "memory.current").write_text(f"{usage}\n")
        (root / "user.slice" / "job" / "memory.max").write_text("max\n")
        me.write_text("0::/user.slice/job\n")
    else:
        (root / "memory" / "job").mkdir(parents=True)
        (root / "memory" / "job" / "memory.limit_in_bytes").write_text(f"{limit}\n")
        (root / "memory" / "job" / "memory.usage_in_bytes").write_text(f"{usage}\n")
        (root / "memory" / "memory.limit_in_bytes").write_text("9223372036854771712\n")
        me.write_text("4:memory:/job\n0::/\n")
    return root, me


@pytest.mark.parametrize("version", ["v2", "v1"])
def test_the_cgroups_memory_limit_is_read_up_the_hierarchy(version, tmp_path):
    root, me = _cgroup_tree(tmp_path, version, str(16 << 30), 3 << 30)
    assert run_budget.cgroup_room(root, me) == 13 << 30  # a parent's memory.max binds the child
    root, me = _cgroup_tree(tmp_path / "none", version, "max" if version == "v2" else "9223372036854771712", 0)
    assert run_budget.cgroup_room(root, me) is None


def test_the_cgroups_limit_refuses_a_run(tmp_path, monkeypatch, capfd):
    root, me = _cgroup_tree(tmp_path, "v2", str(1 << 30), 0)
    real = run_budget.cgroup_room
    monkeypatch.setattr(run_budget, "cgroup_room", lambda: real(root, me))
    code, err = _cli(["run", "--out", str(tmp_path / "run"), "--quiet", "--duration", "2000"], capfd)
    assert code == 2
    assert "more than what the cgroup's memory limit leaves (1.07 GB)" in err and err.count("\n") == 1


# -- an allocation that fails anyway --------------------------------------------------------


def test_an_allocation_failure_is_one_line_naming_the_key_exit_2(tmp_path, monkeypatch, capfd):
    from quavmj.simulation import prepared

    def no_memory(*args, **kwargs):
        raise MemoryError("Unable to allocate 12.0 GiB for an array with shape (4000, 4, 100000)")

    monkeypatch.setattr(prepared, "make_log", no_memory)
    code, err = _cli(["run", "--out", str(tmp_path / "run"), *SHORT], capfd)
    assert code == 2
    assert err.startswith("quavmj: error: duration: out of memory (Unable to allocate 12.0 GiB") and err.count("\n") == 1
    assert "internal error" not in err and "simulate less" in err


def test_an_mmap_that_fails_for_memory_is_a_memory_error(monkeypatch):
    def enomem(*args, **kwargs):
        raise OSError(errno.ENOMEM, "Cannot allocate memory")

    monkeypatch.setattr(mmap, "mmap", enomem)
    with pytest.raises(MemoryError, match=r"Unable to allocate .* GiB for an array with shape \(1000, 1000\)"):
        memory.log_zeros((1000, 1000))
