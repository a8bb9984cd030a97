"""The memory a run will need, estimated before anything large is allocated, and the refusal of a
run that would not fit.

Why: ``duration = 1e9`` ended in a ``MemoryError`` traceback and ``duration = 3000`` grew to 3 GB
and was killed; the log is allocated up front (faulted in lazily, so the kernel only notices
late). What a run holds, per agent (``quavmj.simulation.buffers.make_log``,
``quavmj.simulation.stages.measure``): every logged row (``output.log_every``) 26 float64 of
state, commands and disturbances, one flag, the controller's signals and one float64 per loop;
the series assembled from the log when the files are written (about as large again, plus ~40
float64 of bounds, references and estimates); at every physics step the measure stage's tracking
error (float64) and one flag per loop. Besides (each only when its stage runs): the network's
delay lines (a ring of ``max delay + 2`` steps of every agent's state or commands, and two
``(links, slots)`` int64 queues per channel: ``network.neighbours.latency = 1e6`` asked for
179 GiB), the sensors' latency ring (22 float64 per agent per step of ``sensors.mocap.latency``),
their logs (and the series copied from them), and with ``output.record`` the window of series the
recording writer holds (a quarter of the run, ``quavmj.outputs.rerun.writer_thread.WINDOWS``).

The run is refused (exit 2, before anything is written) when the estimate exceeds the least of
the memory available now (``MemAvailable``), the room left under the address-space limit
(``RLIMIT_AS``, ``ulimit -v``), under the cgroup's ``memory.max`` (v2; v1 ``memory.limit_in_bytes``)
and the cap ``QUAVMJ_MEMORY_LIMIT`` (bytes, or with a K/M/G suffix), naming the key whose buffers
are the largest part and the way out. An allocation that fails anyway (:func:`out_of_memory`) is
the same kind of one line, never an internal error.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from quavmj.config.scenario import Scenario
from quavmj.config.schema import ConfigError
from quavmj.config.tables.sensing import every_of, steps_of

__all__ = ["LIMIT_ENV", "Budget", "cgroup_room", "check", "estimate", "memory_limit", "out_of_memory", "scene_build_note"]

LIMIT_ENV = "QUAVMJ_MEMORY_LIMIT"
#: float64 per agent and logged row in the log (pos 3, vel 3, quat 4, euler 3, omega 3, thrust 1,
#: torque 3, dist_true_p 3, dist_true_att 3), and what the written series adds beyond a copy.
LOG_FLOATS, SERIES_EXTRA_FLOATS = 26, 40


#: Building the MuJoCo scene, per agent (measured on the 2-core VM, loaded: 46 ms at N = 100,
#: 38 ms at N = 400; the audit saw ~20 ms); a run of at least LARGE_N agents says so first.
SCENE_S_PER_AGENT, LARGE_N = 0.04, 500


def scene_build_note(n: int) -> str:
    """What to tell the user before a scene of ``n`` agents is built (empty below LARGE_N)."""
    if n < LARGE_N:
        return ""
    s = SCENE_S_PER_AGENT * n
    when = f"{s / 60:.0f} min" if s >= 120 else f"{s:.0f} s"
    return (f"N = {n} agents: building the scene takes about {when} here ({SCENE_S_PER_AGENT * 1e3:.0f} ms per agent), "
            "before the first step")


@dataclass(frozen=True)
class Budget:
    """Bytes a run needs: the log and its series (per logged row), the per-step arrays, and the
    buffers of the optional stages by the key that sizes them (``parts``)."""

    log: int
    series: int
    per_step: int
    parts: tuple[tuple[str, int], ...] = ()  # (key, bytes) of the network, sensor and recording buffers

    @property
    def total(self) -> int:
        """All the bytes, the figure the memory check compares."""
        return self.log + self.series + self.per_step + sum(b for _, b in self.parts)

    def largest(self) -> tuple[str, int]:
        """The key whose buffers are the largest part, and their bytes (``duration`` for the log)."""
        return max((("duration", self.log + self.series + self.per_step), *self.parts), key=lambda kv: kv[1])


#: float64 of one agent's state in the sensors' latency ring (pos 3, vel 3, quat 4, R 9, euler 3).
SENSOR_RING_FLOATS = 22


def _link_queues(spec, h: float, links: int, every: int) -> tuple[int, int]:
    """``(max delay in steps, bytes of the in-flight queues)`` of ``links`` links (quavmj.network.links)."""
    from quavmj.network.links import link_model

    max_delay = link_model(spec, h).max_delay
    return max_delay, 2 * 8 * links * (max_delay // max(1, every) + 2)


def estimate(sc: Scenario, n_signals: int, n_loops: int, neighbour_links: int | None = None,
             control_every: int = 1) -> Budget:
    """The memory of ``sc``'s run with a controller of ``n_signals`` signals and ``n_loops`` loops
    (``neighbour_links``: the links of its neighbour channel, default every ordered pair;
    ``control_every``: physics steps per control step, the command senders' period)."""

    n, steps, h = sc.n, sc.steps, sc.physics.timestep
    rows = -(-steps // sc.output.log_every)
    row = n * (8 * (LOG_FLOATS + n_signals + n_loops) + 1)
    series = rows * (row + n * 8 * SERIES_EXTRA_FLOATS)
    per_step = steps * (n * (8 + n_loops) + 8 + 3 * 3 * 8)  # + t and the leader's pos, vel, acc
    parts: list[tuple[str, int]] = []
    net = sc.network
    if net.enabled:
        e = n * (n - 1) if neighbour_links is None else neighbour_links
        delay, queues = _link_queues(net.neighbours, h, e, every_of(net.neighbour_rate, h))
        logged = rows * (e * (8 + 1 + 12) + 1)  # age, live, counts; the tree flag
        lost = steps * e  # each link's loss flag at every step (link_lost: the recording's markers)
        parts.append(("network.neighbours.latency", (delay + 2) * n * 6 * 8 + queues + 2 * logged + lost))
    if net.command_link == "radio":
        e = n * max(1, n_loops)
        delay, queues = _link_queues(net.commands, h, e, control_every)
        logged = rows * n * (8 + 24 + max(1, n_loops) * (1 + 4))
        lost = steps * n * max(1, n_loops)  # each loop's loss flag at every step (lost_<loop>)
        parts.append(("network.commands.latency", (delay + 2) * n * 4 * 8 + queues + 2 * logged + lost))
    if sc.sensors.enabled:
        ring = (steps_of(sc.sensors.mocap.latency, h) + 1) * n * SENSOR_RING_FLOATS * 8
        parts.append(("sensors.mocap.latency", ring + 2 * rows * n * 12 * 8))
    if sc.output.record:
        from quavmj.outputs.rerun.writer_thread import WINDOWS

        parts.append(("output.record", series // WINDOWS))
    return Budget(rows * row, series, per_step, tuple(parts))


def _parse_size(text: str) -> int:
    text = text.strip().upper().removesuffix("B")
    scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}.get(text[-1:], 1)
    number = text[:-1] if scale > 1 else text
    try:
        value = float(number)
    except ValueError:
        raise ConfigError(LIMIT_ENV, f"expected bytes, optionally with K, M, G or T, got {text!r}") from None
    if not value > 0:
        raise ConfigError(LIMIT_ENV, f"must be > 0, got {text!r}")
    return int(value * scale)


def _available() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _vm_size() -> int:
    """This process's address space now (``VmSize``), bytes; 0 if unknown."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0


def _address_space_room() -> int | None:
    """What ``RLIMIT_AS`` (``ulimit -v``) leaves this process to map, bytes; None if unlimited."""
    try:
        import resource
    except ImportError:  # not POSIX
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY or soft < 0:
        return None
    return max(0, soft - _vm_size())


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None  # "max": no limit


#: cgroup v1 reports "no limit" as a huge number (PAGE_COUNTER_MAX pages).
_V1_UNLIMITED = 1 << 60


def cgroup_room(root: Path = Path("/sys/fs/cgroup"), self_cgroup: Path = Path("/proc/self/cgroup")) -> int | None:
    """The least room (limit - usage, bytes) of this process's memory cgroup and its ancestors;
    None when no limit applies or none can be read. cgroup v2 ``memory.max`` / ``memory.current``,
    else v1 ``memory.limit_in_bytes`` / ``memory.usage_in_bytes``."""
    try:
        lines = self_cgroup.read_text().splitlines()
    except OSError:
        return None
    v2 = v1 = None
    for line in lines:
        hierarchy, _, rest = line.partition(":")
        controllers, _, rel = rest.partition(":")
        if hierarchy == "0" and controllers == "":
            v2 = rel
        elif "memory" in controllers.split(","):
            v1 = rel
    candidates: list[tuple[Path, str, str]] = []
    if v2 is not None and (root / "cgroup.controllers").exists():
        candidates.append((root, v2, "v2"))
    if v1 is not None and (root / "memory").is_dir():
        candidates.append((root / "memory", v1, "v1"))
    rooms = []
    for base, rel, version in candidates:
        folder = base / rel.lstrip("/")
        if not folder.is_dir():  # a cgroup namespace: the mount's root is this process's cgroup
            folder = base
        while True:
            limit_name, usage_name = (("memory.max", "memory.current") if version == "v2" else
                                      ("memory.limit_in_bytes", "memory.usage_in_bytes"))
            limit = _read_int(folder / limit_name)
            if limit is not None and limit < _V1_UNLIMITED:
                rooms.append(max(0, limit - (_read_int(folder / usage_name) or 0)))
            if folder == base:
                break
            folder = folder.parent
    return min(rooms) if rooms else None


def memory_limit() -> tuple[int, str] | None:
    """The least of the configured cap, the available memory, the room under ``RLIMIT_AS`` and
    under the cgroup's memory limit, and what it is; None if none is known."""
    limits = []
    if os.environ.get(LIMIT_ENV):
        limits.append((_parse_size(os.environ[LIMIT_ENV]), f"the cap {LIMIT_ENV}"))
    available = _available()
    if available is not None:
        limits.append((available, "the memory available"))
    room = _address_space_room()
    if room is not None:
        limits.append((room, "what the address-space limit (ulimit -v) leaves"))
    room = cgroup_room()
    if room is not None:
        limits.append((room, "what the cgroup's memory limit leaves"))
    return min(limits) if limits else None


def _gb(n: int) -> str:
    return f"{n / 1e9:.2f} GB" if n >= 10**7 else f"{n / 1e6:.2f} MB"


def _way_out(sc: Scenario, budget: Budget, key: str) -> str:
    if key == "duration":
        per_step_share = budget.per_step / max(1, budget.log + budget.series + budget.per_step)
        fewer = ("" if per_step_share > 0.5 else
                 f"log fewer rows (output.log_every = {sc.output.log_every * 10}) or ")
        return f"{fewer}simulate less"
    if key == "output.record":
        return "record less (output.log_every) or leave output.record off"
    return f"a shorter {key}" + (" (and jitter)" if key.startswith("network") else "")


def _what(sc: Scenario, budget: Budget, key: str, part: int) -> str:
    log = (f"{_gb(budget.log + budget.series)} for its log of {-(-sc.steps // sc.output.log_every)} rows x "
           f"{sc.n} agents, {_gb(budget.per_step)} for {sc.steps} steps")
    if key == "duration":
        return log
    return f"{_gb(part)} for the buffers {key} sizes, {log}"


def check(sc: Scenario, n_signals: int, n_loops: int, neighbour_links: int | None = None,
          control_every: int = 1) -> Budget:
    """:func:`estimate`, refused with a ConfigError (one line: the estimate, the limit, the way out,
    named by the key of the largest part) when it exceeds :func:`memory_limit`."""
    budget = estimate(sc, n_signals, n_loops, neighbour_links, control_every)
    limit = memory_limit()
    if limit is not None and budget.total > limit[0]:
        key, part = budget.largest()
        raise ConfigError(key, (
            f"this run needs about {_gb(budget.total)} of memory ({_what(sc, budget, key, part)}), more than "
            f"{limit[1]} ({_gb(limit[0])}): {_way_out(sc, budget, key)}"))
    return budget


def out_of_memory(sc: Scenario, err: BaseException, n_signals: int = 0, n_loops: int = 2) -> ConfigError:
    """An allocation that failed anyway (a limit the estimate did not see, memory taken meanwhile):
    the one-line error naming the key whose buffers are the largest part of the run."""
    budget = estimate(sc, n_signals, n_loops)
    key, part = budget.largest()
    first = str(err).splitlines()[0] if str(err) else type(err).__name__
    return ConfigError(key, f"out of memory ({first}); this run needs about {_gb(budget.total)} "
                            f"({_what(sc, budget, key, part)}): {_way_out(sc, budget, key)}")
