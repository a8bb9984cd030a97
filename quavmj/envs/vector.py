"""``FormationVectorEnv``: many ``FormationEnv`` copies stepped in several processes, this one included.

Why not ``gymnasium.vector.AsyncVectorEnv``: it steps every copy in a worker process and keeps the
calling process as a third party that only forwards and batches. On a two-core machine the two
workers and the caller then share two cores (measured here: two workers about as fast as one
environment in the caller; docs/environments.md). This vector environment splits the copies into
``workers`` contiguous groups: group 0 is stepped in the calling process while the others step in
spawned worker processes, so every process does environment work. The actions travel in one shared
float64 buffer and each copy writes its result into its row of another (:class:`_Layout`), so a step
costs one byte to each worker and, unless an info's strings changed, an empty message back (no
pickling: a pickled step had cost 100-150 µs of a 1 ms step here), and the caller batches every
copy's row at once.

Semantics are gymnasium 1.x's: batched Box spaces, ``reset(seed=s)`` seeds copy i with ``s + i``,
autoreset ``NEXT_STEP`` (the step after an episode ends resets that copy and returns its first
observation with reward 0), infos batched with their ``_key`` masks as ``VectorEnv._add_info``
batches them (``tests/envs/test_vector_env.py`` compares with ``SyncVectorEnv``). Workers end with the
calling process however it ends (``quavmj.processes.lifetime``).
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import traceback
from typing import Any, Callable

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quavmj.envs.formation_env import FormationEnv

__all__ = ["FormationVectorEnv"]

#: The two short messages of a step (any other message is a pickle, which starts with b"\x80").
#: To a worker: step your copies with the actions in your rows of the shared action buffer.
_STEP = b"s"
#: From a worker: done, and the infos' other entries are the same as in your last answer.
_SAME = b""


def _same(a: list[dict], b: list[dict] | None) -> bool:
    """Whether two answers' infos' other entries are equal (strings, as a rule; anything that does not
    compare as one bool counts as different)."""
    try:
        return b is not None and bool(a == b)
    except (ValueError, TypeError):
        return False


class _Layout:
    """Where a copy's step result sits in its row of the shared float64 buffer.

    A row holds the observation, the reward, ``terminated``, ``truncated``, every numeric ``info``
    entry (``Episode.info_schema``: ints and bools are exact in float64) and one presence flag per
    entry; an info's other entries (the strings ``termination`` and ``message``) travel in the
    worker's answer. Reading every row at once gives the batched arrays and ``_key`` masks that
    ``VectorEnv._add_info`` would build, with one array operation per key for all copies.
    """

    def __init__(self, obs_shape: tuple[int, ...], schema: dict[str, tuple[tuple[int, ...], np.dtype]]) -> None:
        self.obs_shape = obs_shape
        at = int(np.prod(obs_shape))
        self.obs = slice(0, at)
        self.reward, self.terminated, self.truncated = at, at + 1, at + 2
        at += 3
        self.entries: dict[str, tuple[slice, tuple[int, ...], np.dtype, int]] = {}
        for j, (key, (shape, dtype)) in enumerate(schema.items()):
            size = int(np.prod(shape))
            self.entries[key] = (slice(at, at + size), shape, np.dtype(dtype), j)
            at += size
        self.present = slice(at, at + len(schema))
        self.width = at + len(schema)
        self._plans: dict[bytes, tuple] = {}  # read's plans, by the presence flags' bytes

    def views(self, row: np.ndarray) -> dict:
        """``row``'s parts shaped as what they hold (made once per row; :meth:`write` fills them)."""
        out = {key: row[where].reshape(shape) for key, (where, shape, _, _) in self.entries.items()}
        out[None] = (row[self.obs].reshape(self.obs_shape), row[self.present])
        return out

    def write(self, row: np.ndarray, views: dict, obs: np.ndarray, reward: float, terminated: bool,
              truncated: bool, info: dict) -> dict:
        """Fill ``row`` (through its :meth:`views`); returns the info's entries that are not in the row."""
        obs_view, flags = views[None]
        obs_view[...] = obs
        row[self.reward], row[self.terminated], row[self.truncated] = reward, terminated, truncated
        flags[:] = 0.0
        rest = {}
        for key, value in info.items():
            view = views.get(key)
            if view is None:
                rest[key] = value
            else:
                view[...] = value
                flags[self.entries[key][3]] = 1.0
        return rest

    def read(self, rows: np.ndarray, rests: list[dict]) -> tuple:
        """``(obs, rewards, terminated, truncated, infos)`` of every copy, as fresh arrays.

        One copy of the rows; each info entry is a view into it (float entries) or a cast of it. Which
        entries each copy's info held is planned once per pattern of presence flags (:meth:`_plan`):
        from one step to the next the pattern rarely changes.
        """
        m, block = rows.shape[0], rows.copy()
        flags = block[:, self.present]
        plan = self._plans.get(flags.tobytes())
        if plan is None:
            plan = self._plan(flags)
        entries, masks = plan
        masks = masks.copy()  # this step's masks: one fresh array, a row per entry
        infos: dict = {}
        for (key, mask_key, where, shape, dtype, absent), mask in zip(entries, masks):
            value = block[:, where].reshape(shape)
            if dtype is not None:
                value = value.astype(dtype)
            if absent is not None:  # absent where the copy's info had no such entry: 0, as _add_info
                value[absent] = 0
            infos[key], infos[mask_key] = value, mask
        if _same(rests, rests[:1] * len(rests)):  # the usual case: every copy's strings alike
            for key, value in rests[0].items():
                values = np.empty(m, dtype=object)
                values.fill(value)
                infos[key], infos[f"_{key}"] = values, np.ones(m, dtype=bool)
            rests = []
        for key in dict.fromkeys(k for rest in rests for k in rest):  # object arrays, None where absent
            values, mask = np.full(m, None, dtype=object), np.zeros(m, dtype=bool)
            for i, rest in enumerate(rests):
                if key in rest:
                    values[i], mask[i] = rest[key], True
            infos[key], infos[f"_{key}"] = values, mask
        obs = block[:, self.obs].reshape(m, *self.obs_shape)
        return obs, block[:, self.reward], block[:, self.terminated] != 0.0, block[:, self.truncated] != 0.0, infos

    def _plan(self, flags: np.ndarray) -> tuple[list[tuple], np.ndarray]:
        """For presence flags ``(copies, entries)``: each entry some copy holds, as ``(key, its mask's
        key, columns, batched shape, dtype to cast to or None, copies to zero or None)``, and their
        masks ``(held entries, copies)``."""
        m, masks = flags.shape[0], flags.T != 0.0  # (entries, copies)
        entries, held = [], []
        for key, (where, shape, dtype, j) in self.entries.items():
            if masks[j].any():
                absent = None if masks[j].all() else ~masks[j]
                cast = None if dtype == np.float64 else dtype
                entries.append((key, f"_{key}", where, (m, *shape), cast, absent))
                held.append(j)
        if len(self._plans) >= 64:  # many patterns (copies ending at different steps): keep the newest
            self._plans.clear()
        plan = self._plans[flags.tobytes()] = (entries, masks[held])
        return plan


class _Group:
    """Copies stepped one after another in one process, with ``NEXT_STEP`` autoreset; each writes its
    result into its row (``_Layout``)."""

    def __init__(self, env_kwargs: dict, m: int) -> None:
        self.envs = [FormationEnv(**env_kwargs) for _ in range(m)]
        self.ended = np.zeros(m, dtype=bool)
        self.rows: np.ndarray | None = None
        self.layout: _Layout | None = None

    def attach(self, layout: _Layout, rows: np.ndarray) -> None:
        self.layout, self.rows = layout, rows
        self.views = [layout.views(row) for row in rows]

    def reset(self, seeds: list, options: dict | None) -> list[dict]:
        rests = []
        for i, (env, seed) in enumerate(zip(self.envs, seeds)):
            obs, info = env.reset(seed=seed, options=options)
            rests.append(self.layout.write(self.rows[i], self.views[i], obs, 0.0, False, False, info))
        self.ended[:] = False
        return rests

    def step(self, actions: np.ndarray) -> list[dict]:
        rests = []
        for i, env in enumerate(self.envs):
            if self.ended[i]:  # the step after an episode ended: a new episode (reward 0, not ended)
                obs, info = env.reset()
                result = (obs, 0.0, False, False, info)
            else:
                result = env.step(actions[i])
            self.ended[i] = result[2] or result[3]
            rests.append(self.layout.write(self.rows[i], self.views[i], *result))
        return rests

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _layout_of(env: FormationEnv) -> _Layout:
    return _Layout(env.observation_space.shape, env.episode.info_schema())


def _serve(conn, env_kwargs: dict, m: int, shared, actions, first: int, cpu: int | None) -> None:
    """A worker process: build its group on rows ``first:first + m`` of the shared buffers, then answer
    messages until ``close``: ``_STEP`` (its actions are in the shared action rows) or a pickled
    ``(command, payload)``; a step's answer is ``_SAME`` when the infos' other entries did not change."""
    from quavmj.processes.lifetime import end_with_parent

    end_with_parent()
    if cpu is not None:  # its own core: woken by a message, it must not preempt the caller on the caller's core
        os.sched_setaffinity(0, {cpu})
    try:
        group = _Group(env_kwargs, m)
        layout = _layout_of(group.envs[0])
        group.attach(layout, np.frombuffer(shared, dtype=np.float64).reshape(-1, layout.width)[first:first + m])
        mine = np.frombuffer(actions, dtype=np.float64).reshape(-1, *group.envs[0].action_space.shape)
        mine = mine[first:first + m]
    except Exception as err:  # noqa: BLE001 - reported to the caller, which raises it
        conn.send(("error", _one_line(err)))
        return
    conn.send(("ok", None))
    last = None  # the infos' other entries of the last answer
    while True:
        try:
            message = conn.recv_bytes()
        except (EOFError, KeyboardInterrupt):
            return
        try:
            if message == _STEP:
                rests = group.step(mine)
            else:
                command, payload = pickle.loads(message)
                if command == "close":
                    group.close()
                    conn.send(("ok", None))
                    return
                rests = group.reset(*payload)
        except Exception as err:  # noqa: BLE001
            conn.send(("error", _one_line(err)))
            continue
        if _same(rests, last):
            conn.send_bytes(_SAME)
        else:
            conn.send(("ok", rests))
            last = rests


def _one_line(err: BaseException) -> str:
    return "".join(traceback.format_exception_only(type(err), err)).strip().splitlines()[-1]


class FormationVectorEnv(VectorEnv):
    """``num_envs`` copies of ``FormationEnv(**env_kwargs)`` in ``workers`` processes (this one included).

    Args:
        num_envs: copies (≥ 1).
        workers: processes that step them (1 ≤ workers ≤ num_envs); 1 steps every copy here.
        pin_workers: give worker g the g-th CPU this process may use (``os.sched_setaffinity``), where
            there are at least ``workers`` of them; the calling process is left unpinned. Off by
            default: on the project's 2-core VM a woken worker sometimes preempted the caller on its
            core (a step's message took 212 µs instead of 57 µs), but over whole runs pinned and
            unpinned workers measured within the VM's spread of each other (docs/environments.md).
        env_kwargs: :class:`~quavmj.envs.FormationEnv`'s arguments (picklable: a scenario name, path or
            table, overrides, control period…); ``render_mode`` is not supported.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 2, workers: int = 2, pin_workers: bool = False, **env_kwargs: Any) -> None:
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs: must be an integer >= 1, got {num_envs!r}")
        if not (isinstance(workers, int) and 1 <= workers <= num_envs):
            raise ValueError(f"workers: must be an integer in [1, num_envs = {num_envs}], got {workers!r}")
        if env_kwargs.get("render_mode") is not None:
            raise ValueError("render_mode: a FormationVectorEnv does not render (render one FormationEnv)")
        self.num_envs = num_envs
        sizes = [len(s) for s in np.array_split(np.arange(num_envs), workers)]
        self._bounds = np.cumsum([0, *sizes])  # group g holds copies bounds[g]:bounds[g + 1]
        self._conns: list = []
        self._procs: list = []
        self.closed = False
        # this process's group first: its first copy lays out the shared rows the workers write into
        self._local = _Group(env_kwargs, sizes[0])
        env = self._local.envs[0]
        self._layout = _layout_of(env)
        shared = multiprocessing.RawArray("d", num_envs * self._layout.width)
        self._rows = np.frombuffer(shared, dtype=np.float64).reshape(num_envs, self._layout.width)
        actions = multiprocessing.RawArray("d", num_envs * int(np.prod(env.action_space.shape)))
        self._actions = np.frombuffer(actions, dtype=np.float64).reshape(num_envs, *env.action_space.shape)
        self._last: list[list[dict] | None] = [None] * (workers - 1)  # each worker's last answer
        self._steps = [_STEP] * (workers - 1)  # a step's messages, one per worker
        self._mine = self._actions[: sizes[0]]  # this process's copies' actions
        self._local.attach(self._layout, self._rows[: sizes[0]])
        ctx = multiprocessing.get_context("spawn")  # never fork a process that holds MuJoCo and compiled code
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        pin = pin_workers and len(cpus) >= workers
        try:
            for g, m in enumerate(sizes[1:], start=1):
                here, there = ctx.Pipe()
                cpu = cpus[g] if pin else None
                args = (there, env_kwargs, m, shared, actions, int(self._bounds[g]), cpu)
                proc = ctx.Process(target=_serve, args=args, daemon=True, name="quavmj-env-worker")
                proc.start()
                there.close()
                self._conns.append(here)
                self._procs.append(proc)
            for g in range(1, workers):
                self._receive(g)  # each worker's group is built (or its error raised here)
        except BaseException:
            self.close()
            raise
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        self.observation_space = batch_space(env.observation_space, num_envs)
        self.action_space = batch_space(env.action_space, num_envs)
        self.render_mode = None

    # ------------------------------------------------------------------------------------------

    def _receive(self, g: int):
        """Group g's answer (g ≥ 1), or a RuntimeError naming the worker and its copies."""
        try:
            message = self._conns[g - 1].recv_bytes()
        except (EOFError, OSError):
            self._ended(g)
        if message == _SAME:
            return self._last[g - 1]
        status, payload = pickle.loads(message)
        if status == "error":
            a, b = self._bounds[g], self._bounds[g + 1] - 1
            raise RuntimeError(f"environment worker {g} (copies {a}-{b}): {payload}")
        self._last[g - 1] = payload
        return payload

    def _ended(self, g: int):
        a, b = self._bounds[g], self._bounds[g + 1] - 1
        proc = self._procs[g - 1]
        proc.join(1.0)
        raise RuntimeError(f"environment worker {g} (copies {a}-{b}) ended (exit code {proc.exitcode}); "
                           "close this vector environment and make a new one")

    def _exchange(self, messages: list[bytes], local: Callable[[], list[dict]]) -> list:
        """Send worker g ``messages[g - 1]``, run ``local()`` here meanwhile, and gather every answer
        in copy order.

        Every worker's answer is read even after an error, so that the next message pairs with its
        answer; the first error is raised (the copies may then be out of step: reset them).
        """
        sent = []
        for conn, message in zip(self._conns, messages):
            try:
                conn.send_bytes(message)
                sent.append(True)
            except OSError:  # a worker that died: _receive says so
                sent.append(False)
        error, results = None, []
        try:
            results.append(local())
        except Exception as err:  # noqa: BLE001 - raised below, once the workers have answered
            error = err
        for g in range(1, len(self._bounds) - 1):
            try:
                results.append(self._receive(g) if sent[g - 1] else self._ended(g))
            except RuntimeError as err:
                error = error or err
        if error is not None:
            raise error
        return results

    def _split(self, x) -> list:
        b = self._bounds
        return [x[b[g]:b[g + 1]] for g in range(len(b) - 1)]

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Every copy's first observation; ``seed``: an int (copy i gets ``seed + i``), a list, or None."""
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: a list of {self.num_envs} seeds (one per copy), got {len(seeds)}")
        parts = self._split(seeds)
        rests = self._exchange([pickle.dumps(("reset", (part, options))) for part in parts[1:]],
                               lambda: self._local.reset(parts[0], options))
        obs, _, _, _, infos = self._layout.read(self._rows, [r for group in rests for r in group])
        return obs, infos

    def step(self, actions):
        """One decision of every copy: ``actions (num_envs, N, 4)``; the workers step while this process
        steps group 0."""
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions: expected shape {self.action_space.shape} (copies, agents, 4), got {a.shape}")
        bad = ~np.isfinite(a)
        if bad.any():
            c, i = (int(x) for x in np.argwhere(bad)[0][:2])
            raise ValueError(f"actions: copy {c}, agent {i}: non-finite value {a[c, i].tolist()}")
        self._actions[...] = a
        rests = self._exchange(self._steps, lambda: self._local.step(self._mine))
        return self._layout.read(self._rows, [r for group in rests for r in group])

    def close_extras(self, **kwargs: Any) -> None:
        """Stop the worker processes (killed after 5 s without an answer) and close the local copies."""
        for conn in self._conns:
            try:
                conn.send(("close", None))
                if conn.poll(5.0):
                    conn.recv()
            except (OSError, EOFError):
                pass
        for proc in self._procs:
            proc.join(5.0)
            if proc.is_alive():
                proc.kill()
        for conn in self._conns:
            conn.close()
        self._local.close()
        self._conns, self._procs = [], []
