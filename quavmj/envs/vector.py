"""``FormationVectorEnv``: many ``FormationEnv`` copies stepped in several processes, this one included.

Why not ``gymnasium.vector.AsyncVectorEnv``: it steps every copy in a worker process and keeps the
calling process as a third party that only forwards and batches. On a two-core machine the two
workers and the caller then share two cores (measured here: two workers about as fast as one
environment in the caller; README "Environments"). This vector environment splits the copies into
``workers`` contiguous groups: group 0 is stepped in the calling process while the others step in
spawned worker processes, so every process does environment work. Each copy writes its result into
its row of one shared float64 buffer (:class:`_Layout`), so a step costs one short message each way
per worker, and the caller batches every copy's row at once.

Semantics are gymnasium 1.x's: batched Box spaces, ``reset(seed=s)`` seeds copy i with ``s + i``,
autoreset ``NEXT_STEP`` (the step after an episode ends resets that copy and returns its first
observation with reward 0), infos batched with their ``_key`` masks as ``VectorEnv._add_info``
batches them (``tests/test_vector_env.py`` compares with ``SyncVectorEnv``). Workers end with the
calling process however it ends (``quavmj.studies.worker_lifetime``).
"""

from __future__ import annotations

import multiprocessing
import os
import traceback
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quavmj.envs.formation_env import FormationEnv

__all__ = ["FormationVectorEnv"]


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

        One copy of the rows; each info entry is a view into it (float entries) or a cast of it.
        """
        m, block = rows.shape[0], rows.copy()
        obs = block[:, self.obs].reshape(m, *self.obs_shape)
        masks = block[:, self.present].T != 0.0  # (entries, copies)
        seen = masks.any(axis=1).tolist()
        everywhere = masks.all(axis=1).tolist()
        infos: dict = {}
        for key, (where, shape, dtype, j) in self.entries.items():
            if seen[j]:
                value = block[:, where].reshape(m, *shape)
                if dtype != np.float64:
                    value = value.astype(dtype)
                if not everywhere[j]:  # absent where the copy's info had no such entry: 0, as _add_info
                    value[~masks[j]] = 0
                infos[key], infos[f"_{key}"] = value, masks[j]
        for key in dict.fromkeys(k for rest in rests for k in rest):  # object arrays, None where absent
            values, mask = np.full(m, None, dtype=object), np.zeros(m, dtype=bool)
            for i, rest in enumerate(rests):
                if key in rest:
                    values[i], mask[i] = rest[key], True
            infos[key], infos[f"_{key}"] = values, mask
        return obs, block[:, self.reward], block[:, self.terminated] != 0.0, block[:, self.truncated] != 0.0, infos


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


def _serve(conn, env_kwargs: dict, m: int, shared, first: int, cpu: int | None) -> None:
    """A worker process: build its group on rows ``first:first + m`` of the shared buffer, then answer
    ``(command, payload)`` messages until ``close``."""
    from quavmj.studies.worker_lifetime import end_with_parent

    end_with_parent()
    if cpu is not None:  # its own core: woken by a message, it must not preempt the caller on the caller's core
        os.sched_setaffinity(0, {cpu})
    try:
        group = _Group(env_kwargs, m)
        layout = _layout_of(group.envs[0])
        group.attach(layout, np.frombuffer(shared, dtype=np.float64).reshape(-1, layout.width)[first:first + m])
    except Exception as err:  # noqa: BLE001 - reported to the caller, which raises it
        conn.send(("error", _one_line(err)))
        return
    conn.send(("ok", None))
    while True:
        try:
            command, payload = conn.recv()
        except (EOFError, KeyboardInterrupt):
            return
        try:
            if command == "step":
                conn.send(("ok", group.step(payload)))
            elif command == "reset":
                conn.send(("ok", group.reset(*payload)))
            elif command == "close":
                group.close()
                conn.send(("ok", None))
                return
        except Exception as err:  # noqa: BLE001
            conn.send(("error", _one_line(err)))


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
            unpinned workers measured within the VM's spread of each other (README "Environments").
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
        self._local.attach(self._layout, self._rows[: sizes[0]])
        ctx = multiprocessing.get_context("spawn")  # never fork a process that holds MuJoCo and compiled code
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        pin = pin_workers and len(cpus) >= workers
        try:
            for g, m in enumerate(sizes[1:], start=1):
                here, there = ctx.Pipe()
                cpu = cpus[g] if pin else None
                proc = ctx.Process(target=_serve, args=(there, env_kwargs, m, shared, int(self._bounds[g]), cpu),
                                   daemon=True, name="quavmj-env-worker")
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
        a, b = self._bounds[g], self._bounds[g + 1] - 1
        try:
            status, payload = self._conns[g - 1].recv()
        except (EOFError, OSError):
            self._ended(g)
        if status == "error":
            raise RuntimeError(f"environment worker {g} (copies {a}-{b}): {payload}")
        return payload

    def _ended(self, g: int):
        a, b = self._bounds[g], self._bounds[g + 1] - 1
        proc = self._procs[g - 1]
        proc.join(1.0)
        raise RuntimeError(f"environment worker {g} (copies {a}-{b}) ended (exit code {proc.exitcode}); "
                           "close this vector environment and make a new one")

    def _exchange(self, command: str, payloads: list, local) -> list:
        """Send each worker its ``(command, payload)``, run ``local(payloads[0])`` here meanwhile, and
        gather every answer in copy order.

        Every worker's answer is read even after an error, so that the next message pairs with its
        answer; the first error is raised (the copies may then be out of step: reset them).
        """
        sent = []
        for conn, payload in zip(self._conns, payloads[1:]):
            try:
                conn.send((command, payload))
                sent.append(True)
            except OSError:  # a worker that died: _receive says so
                sent.append(False)
        error, results = None, []
        try:
            results.append(local(payloads[0]))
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
        rests = self._exchange("reset", [(part, options) for part in self._split(seeds)],
                               lambda p: self._local.reset(*p))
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
        rests = self._exchange("step", self._split(a), self._local.step)
        return self._layout.read(self._rows, [r for group in rests for r in group])

    def close_extras(self, **kwargs: Any) -> None:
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
