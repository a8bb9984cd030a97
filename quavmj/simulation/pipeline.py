"""One step of a run, declared once: :data:`PIPELINE`.

A step is an ordered list of small stages (crazyflow's step pipeline, here compiled): each is a
numba function ``stage(k, w)`` of the step index and the run's
:class:`~quavmj.simulation.buffers.StepData`, returning 0 to go on (a stage declared ``stops``
may return a nonzero code that ends the run at step k). Two stages are placeholders filled per
run: ``control`` (the controller's compiled kernel, or its Python ``step``) and ``mj_step``
(MuJoCo's integrator, called through its C entry point).

Both loops are produced from this one declaration by :func:`compile_plan`:

* the **compiled loop**: the source of one numba function that runs the stages in order for the
  steps of a chunk is generated from :data:`PIPELINE`, written to quavmj's numba cache folder
  (keyed by its hash) and imported, so that numba caches it like any other module;
* the **Python loop**, for runs where some stage must run in Python (a controller without a
  kernel, a user's per-step disturbance): the stages between those are generated the same way
  as compiled *segments*, and :func:`run_python` calls segments and Python stages in the
  declared order.

Compile time. A stage declared ``inline="always"`` is inlined by numba into the generated loop,
so its body is typed, lowered and optimised again in every loop that contains it; a stage that is
called is typed, lowered and optimised once and cached, and every loop only links its LLVM IR in
(the final module pass and the machine code are still per loop). The stages every run has
(``quavmj.simulation.stages.core``, the envelope checks, ``measure``) are inlined, because a call
copies the whole :class:`~quavmj.simulation.buffers.StepData` (all stages called made a step
~11 % slower); the realism stages, each in some loops only, and the controller's kernel are
called (no per-step cost measured). Inside the inlined stages an array assignment goes through
``stages.copy_into``: inlined, each ``a[r] = b`` cost ~0.3 s of compile in every loop. With that
split a paper loop compiles in ~9 s instead of ~23 s, one with sensors and the network in ~14 s
instead of ~54 s (this VM, its stages already cached; its speed varies up to 2x). What is left is
mostly the loop's own body: optimising it, and the wrapper that unboxes StepData's 66 arrays from
Python (the generated functions have no cfunc wrapper, which would be a second one).

One loop for every realism combination (issue 37). Each combination of stages was its own
generated loop, compiled afresh (the loop's machine code includes that of every stage it calls):
10-22 CPU s per new combination. A fully compiled run whose stages are not the paper's now runs
the *shared realism loop* (:func:`_realism_source`): every stage of :data:`PIPELINE`, each stage
with a ``when`` behind the run's flag ``on[i]``, and for the stages the run leaves off a null state
of the same numba type (``quavmj.simulation.loops.null_states``), so that every combination has one
signature per controller and a further combination compiles nothing. The paper's stages keep their
lean loop (same source as before: the reference runs' bits and speed). :meth:`Plan.chunk_args`
turns the run's arguments into the loop's.

Adding a stage: write its function (``f(k, w)``, or ``f(k, w, state)`` with a ``state`` factory
``make(run) -> NamedTuple of arrays`` called once per run) in its own module and insert one
:class:`Stage` line below; a stage with a state joins the shared realism loop once its null form is
added to ``quavmj.simulation.loops.null_states`` (until then it gets a loop per combination).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from quavmj.cache import generated_code_dir

__all__ = ["Stage", "PIPELINE", "CONTROL", "MJ_STEP", "Plan", "compile_plan", "compile_span", "run_python",
           "describe", "select", "RealismArgs"]

#: Placeholder kernels of the two stages filled per run.
CONTROL, MJ_STEP = "<controller>", "<mj_step>"


@dataclass(frozen=True)
class Stage:
    """One stage of a step.

    Attributes:
        name: identifier (also the name of a Python-hosted stage, see :func:`compile_plan`).
        kernel: ``"module:function"`` of a numba function ``f(k, w)`` (``f(k, w, state)`` with a
            ``state``), or :data:`CONTROL` / :data:`MJ_STEP`.
        state: ``"module:function"`` of a factory ``make(run) -> state`` called once per run with
            the runner's run record; ``None`` for a stage without state of its own.
        stops: the loop checks the stage's return code and ends the run on a nonzero one.
        doc: one line for docs/architecture.md (tools/docs/generate.py) and :func:`describe`.
        when: ``"module:function"`` of a predicate ``f(scenario) -> bool``: the stage is part of
            a run only where it is true (a realism stage that is off is not in the loop at all,
            so an ideal run is bit for bit what it was). ``None``: always.
        writes: :class:`~quavmj.simulation.buffers.StepData` alias fields (``obs_*``, ``rx_*``)
            the stage fills: a run that includes it gives them arrays of their own.
        report: a module defining ``series(run, state, r0, r1) -> dict`` (the stage's arrays for
            log rows ``[r0, r1)``, added to ``timeseries.npz``) and ``summary(run, state, k_end)
            -> (run-level dict, per-agent list of dicts)`` (merged into ``summary.json``).
    """

    name: str
    kernel: str
    state: str | None = None
    stops: bool = False
    doc: str = ""
    when: str | None = None
    writes: tuple[str, ...] = ()
    report: str | None = None


#: The step, in order (controllers/README.md "One step, in order" for what ``control`` does inside).
PIPELINE: tuple[Stage, ...] = (
    Stage("read_state", "quavmj.simulation.stages.core:read_state",
          doc="MuJoCo qpos/qvel -> position, velocity, quaternion, R, ZYX Euler, body rates"),
    Stage("check_envelope", "quavmj.simulation.envelope:envelope_stage", stops=True,
          doc="stop the run if a state is non-finite or outside the plausibility envelope"),
    Stage("sensors", "quavmj.simulation.stages.sensing:sensors", state="quavmj.simulation.stages.sensing:make",
          when="quavmj.simulation.stages.switches:sensors_on", writes=("obs_pos", "obs_vel", "obs_quat", "obs_R",
                                                                   "obs_euler", "obs_omega"),
          report="quavmj.simulation.stages.sensing",
          doc="the controller's observation: mocap position/velocity/attitude and gyro rates, noisy, delayed, held"),
    Stage("neighbours", "quavmj.simulation.stages.neighbour:neighbours",
          state="quavmj.simulation.stages.neighbour:make", when="quavmj.simulation.stages.switches:neighbours_on",
          report="quavmj.simulation.stages.neighbour",
          doc="neighbour states over the network's links: what each controller last received, and Assumption 3"),
    Stage("control", CONTROL, doc="every control period: the controller's thrust (N,) and body torque (N,3), held between"),
    Stage("check_commands", "quavmj.simulation.envelope:commands_stage", stops=True,
          doc="stop the run if the controller commanded a non-finite thrust or torque"),
    Stage("transmissions", "quavmj.simulation.stages.core:transmissions",
          doc="count each controller loop's transmissions from its flags"),
    Stage("command_link", "quavmj.simulation.stages.command:command_link",
          state="quavmj.simulation.stages.command:make", when="quavmj.simulation.stages.switches:command_link_on",
          writes=("rx_thrust", "rx_torque"), report="quavmj.simulation.stages.command",
          doc="the transmitted commands over the radio: the actuator holds the last one received"),
    Stage("disturbances", "quavmj.simulation.stages.core:disturbances",
          doc="D1, D2 of this step (precomputed per chunk) plus drag on the airspeed"),
    Stage("aerodynamics", "quavmj.simulation.stages.aero:aerodynamics", state="quavmj.simulation.stages.aero:make",
          when="quavmj.simulation.stages.switches:aerodynamics_on",
          doc="rotor drag, ground effect and downwash between agents, added to D1, D2"),
    Stage("separation", "quavmj.simulation.stages.separation:separation",
          state="quavmj.simulation.stages.separation:make", when="quavmj.simulation.stages.switches:collisions_on",
          report="quavmj.simulation.stages.separation",
          doc="minimum distance between agents; a quad-quad contact that starts is an event"),
    Stage("actuation", "quavmj.simulation.stages.core:actuation", when="quavmj.simulation.stages.switches:ideal_airframe",
          doc="ideal airframe: clip the commands to the limits; commands and disturbance wrench into MjData"),
    Stage("actuation", "quavmj.simulation.stages.lag:actuation", state="quavmj.simulation.stages.lag:make",
          when="quavmj.simulation.stages.switches:lagged_airframe", report="quavmj.simulation.stages.lag",
          doc="ideal airframe with airframe.command_lag > 0: the commands through a first-order lag, then as above"),
    Stage("actuation", "quavmj.simulation.stages.rotor:actuation", state="quavmj.simulation.stages.rotor:make",
          stops=True, when="quavmj.simulation.stages.switches:rotor_airframe", report="quavmj.simulation.stages.rotor",
          doc="rotor airframe: mixer, rotor lag, the rotors' wrench and the disturbance wrench into MjData"),
    Stage("log", "quavmj.simulation.stages.core:log", doc="every log_every-th step: one row of the run log"),
    Stage("measure", "quavmj.simulation.stages.measure:measure", state="quavmj.simulation.stages.measure:make",
          doc="every step, whatever is logged: tracking error, constraint margins, transmissions (summary.json)"),
    Stage("mj_step", MJ_STEP, doc="MuJoCo advances the physics by h"),
)


def describe(pipeline: tuple[Stage, ...] = PIPELINE) -> str:
    """The pipeline as a numbered list (``quavmj run --explain``-style help; docs/architecture.md has it as a table)."""
    return "\n".join(f"{i}. {s.name}{' (when enabled)' if s.when else ''}: {s.doc}"
                     for i, s in enumerate(pipeline, 1))


def select(scenario, pipeline: tuple[Stage, ...] | None = None) -> tuple[Stage, ...]:
    """The stages of one run: every stage whose ``when`` holds for ``scenario`` (or has none);
    ``None`` stands for the paper scenario, where every realism stage is off."""
    pipeline = PIPELINE if pipeline is None else pipeline
    if scenario is None and any(s.when for s in pipeline):
        from quavmj.config.scenario import load_scenario  # config sits below simulation

        scenario = load_scenario("paper")
    chosen = tuple(s for s in pipeline if s.when is None or bool(_resolve(s.when)(scenario)))
    names = [s.name for s in chosen]
    twice = sorted({x for x in names if names.count(x) > 1})
    if twice:  # two variants of one stage enabled together: their predicates overlap
        raise ValueError(f"pipeline: more than one variant of stage {twice} is enabled for this scenario")
    return chosen


def _resolve(ref: str) -> Any:
    module, name = ref.split(":")
    return getattr(importlib.import_module(module), name)


# ---------------------------------------------------------------------------------------------
# Code generation


def _kernel_ref(kernel) -> tuple[str, str] | None:
    """``(module, name)`` under which ``kernel`` can be imported by a generated module, if any."""
    py = getattr(kernel, "py_func", None)
    if py is None:
        return None
    module, name = py.__module__, py.__name__
    mod = sys.modules.get(module)
    if module == "__main__" or mod is None or not getattr(mod, "__file__", None):
        return None
    return (module, name) if getattr(mod, name, None) is kernel else None


def _stage_call(stage: Stage, index: int, n_kargs: int, commands: str = "wrench") -> list[str]:
    """The lines of one stage inside a generated step (indented by the caller)."""
    if stage.kernel == MJ_STEP:
        return ["mj_step(m_ptr, d_ptr)"]
    if stage.kernel == CONTROL:
        kargs = "".join(f", ka{i}" for i in range(n_kargs))
        first = "w.rotor_cmd" if commands == "rotors" else "w.thrust"  # protocol v2 ``commands``
        return ["if k % w.control_every == 0:",
                "    control(k, k * w.h, w.obs_pos, w.obs_vel, w.obs_quat, w.obs_R, w.obs_euler, w.obs_omega, w.leader_pos[k], "
                f"w.leader_vel[k], w.leader_acc[k], {first}, w.torque, w.signals, w.transmitted{kargs})"]
    args = f"k, w, st{index}" if stage.state else "k, w"
    if stage.stops:
        return [f"code = stage{index}({args})", "if code != 0:", "    return {stop}"]
    return [f"stage{index}({args})"]


def _imports(pipeline: tuple[Stage, ...], used, kernel_ref, what: str) -> list[str]:
    """A generated module's docstring and imports: stage ``i`` as ``stage<i>``, the kernel as ``control``."""
    lines = [f'"""Generated by quavmj.simulation.pipeline from {what}: do not edit."""', "", "import numba", ""]
    for i in used:
        s = pipeline[i]
        if s.kernel not in (CONTROL, MJ_STEP):
            module, name = s.kernel.split(":")
            lines.append(f"from {module} import {name} as stage{i}  # {s.name}")
    if kernel_ref is not None:
        lines.append(f"from {kernel_ref[0]} import {kernel_ref[1]} as control")
    return lines


def _source(pipeline: tuple[Stage, ...], segments: list[list[int]], kernel_ref, n_kargs: int,
            cache: bool, commands: str = "wrench") -> str:
    """Source of a module defining ``run_chunk`` (one segment: every stage) or ``segment_<i>``."""
    used = sorted({i for seg in segments for i in seg})
    lines = _imports(pipeline, used, kernel_ref, "PIPELINE")
    states = "".join(f", st{i}" for i in used if pipeline[i].state)
    kargs = "".join(f", ka{i}" for i in range(n_kargs))
    flags = f"cache={cache}, nogil=True, no_cfunc_wrapper=True"  # called from Python only
    whole = segments == [list(range(len(pipeline)))]
    for n, seg in enumerate(segments):
        lines += ["", "", f"@numba.njit({flags})"]
        if whole:
            lines += [f"def run_chunk(k0, k1, w, mj_step, m_ptr, d_ptr{states}{kargs}):",
                      "    for k in range(k0, k1):"]
            body, stop, indent = [], "k, code", " " * 8
        else:
            lines += [f"def segment_{n}(k, w, mj_step, m_ptr, d_ptr{states}{kargs}):"]
            body, stop, indent = [], "code", " " * 4
        for i in seg:
            body += [ln.replace("{stop}", stop) for ln in _stage_call(pipeline[i], i, n_kargs, commands)]
        lines += [indent + ln for ln in body]
        lines.append("    return k1, 0" if whole else "    return 0")
    return "\n".join(lines) + "\n"


def _realism_source(pipeline: tuple[Stage, ...], kernel_ref, n_kargs: int, cache: bool, commands: str) -> str:
    """Source of the realism loop: ``run_chunk`` with every stage of ``pipeline`` (all of
    :data:`PIPELINE`), each stage with a ``when`` run only where ``on[i]`` is set. Every scenario that
    enables some realism stage shares it (one compile per controller, not one per combination); the
    states of the stages it leaves off are null states of the same types (``simulation.loops.null_states``)."""
    lines = _imports(pipeline, range(len(pipeline)), kernel_ref, "PIPELINE (the realism loop)")
    states = "".join(f", st{i}" for i, s in enumerate(pipeline) if s.state)
    kargs = "".join(f", ka{i}" for i in range(n_kargs))
    lines += ["", "", f"@numba.njit(cache={cache}, nogil=True, no_cfunc_wrapper=True)",
              f"def run_chunk(k0, k1, w, mj_step, m_ptr, d_ptr, on{states}{kargs}):",
              "    for k in range(k0, k1):"]
    for i, s in enumerate(pipeline):
        call = [ln.replace("{stop}", "k, code") for ln in _stage_call(s, i, n_kargs, commands)]
        if s.when:
            lines += [" " * 8 + f"if on[{i}]:"] + [" " * 12 + ln for ln in call]
        else:
            lines += [" " * 8 + ln for ln in call]
    lines.append("    return k1, 0")
    return "\n".join(lines) + "\n"


def _span_source(pipeline: tuple[Stage, ...], kernel_ref, n_kargs: int, cache: bool, commands: str) -> str:
    """Source of a module defining ``run_span``: from the ``control`` stage of step k0 to just before
    it at step k1 (what a policy-driven caller, ``quavmj.envs``, steps between two decisions)."""
    split = next(i for i, s in enumerate(pipeline) if s.kernel == CONTROL)
    lines = _imports(pipeline, range(len(pipeline)), kernel_ref, "PIPELINE (a span)")
    states = "".join(f", st{i}" for i, s in enumerate(pipeline) if s.state)
    kargs = "".join(f", ka{i}" for i in range(n_kargs))
    lines += ["", "", f"@numba.njit(cache={cache}, nogil=True, no_cfunc_wrapper=True)",
              f"def run_span(k0, k1, head, tail, w, mj_step, m_ptr, d_ptr{states}{kargs}):",
              "    # head: the stages before control at k0 too (an episode's first observation);",
              "    # tail: the stages before control at k1 (not after the last step of a run)",
              "    for k in range(k0, k1 + 1):",
              "        if (k > k0 or head) and (k < k1 or tail):"]
    for i in range(split):
        lines += [" " * 12 + ln.replace("{stop}", "k, code") for ln in _stage_call(pipeline[i], i, n_kargs, commands)]
    lines += ["        if k == k1:", "            return k1, 0"]
    for i in range(split, len(pipeline)):
        lines += [" " * 8 + ln.replace("{stop}", "k, code") for ln in _stage_call(pipeline[i], i, n_kargs, commands)]
    lines.append("    return k1, 0")
    return "\n".join(lines) + "\n"


def _generated_dir() -> Path:
    return generated_code_dir()  # checked private: its modules and __pycache__ are code this process runs


@functools.lru_cache(maxsize=None)
def _load(source: str, kernel=None):
    """Import a generated module: from a file in the cache folder (numba caches it) when it can
    import everything by name, else compiled from the string with ``kernel`` as a global."""
    key = hashlib.sha256(source.encode()).hexdigest()[:20]
    name = f"quavmj_pipeline_{key}"
    if kernel is None:
        path = _generated_dir() / f"{name}.py"
        if not path.exists() or path.read_text() != source:
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(source)
            os.replace(tmp, path)  # atomic: a concurrent process sees the whole file or none
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        return module
    namespace: dict[str, Any] = {"__name__": name, "control": kernel}
    exec(compile(source, f"<{name}>", "exec"), namespace)  # noqa: S102 (our own generated source)
    return type(sys)(name), namespace


# ---------------------------------------------------------------------------------------------
# Plans: what one run executes


@dataclass
class Plan:
    """The executable form of the pipeline for one run.

    ``run_chunk`` is set when every stage is compiled (the compiled loop); otherwise ``parts``
    lists, in the declared order, the compiled segments and the Python-hosted stages, each as a
    ``part(k, bound) -> code`` with ``bound`` the run's arguments (see :meth:`bind`).
    """

    pipeline: tuple[Stage, ...]  # the stages of this run, in order (see :func:`select`)
    run_chunk: Callable | None
    parts: list[tuple[str, Any]]  # ("compiled", segment function) or ("python", stage name)
    state_factories: list[Callable]
    #: Set when ``run_chunk`` is the shared realism loop: how the run's arguments become its own.
    realism: RealismArgs | None = None

    @property
    def compiled(self) -> bool:
        """Whether every stage is compiled, so the whole step runs in ``run_chunk``."""
        return self.run_chunk is not None

    def chunk_args(self, args: tuple) -> tuple:
        """``run_chunk``'s arguments after the step indices, from the run's (``w, mj_step, m_ptr,
        d_ptr``, the plan's stage states, the kernel arguments): the same unless the realism loop
        runs, which also takes the stage flags and a state for every stage of :data:`PIPELINE`."""
        return args if self.realism is None else self.realism.expand(args)

    def with_states(self, states: tuple) -> list[tuple[Stage, Any]]:
        """``(stage, state)`` of every stage of the plan (``state`` ``None`` for a stage without)."""
        it = iter(states)
        return [(s, next(it) if s.state else None) for s in self.pipeline]


@dataclass
class RealismArgs:
    """The realism loop's arguments of one run: ``on[i]`` for every stage of the full pipeline, and
    for each of its stages with a state, the run's own (the index into the plan's states) or a
    null state of the same type."""

    on: Any  # (len(PIPELINE),) bool
    slots: list[tuple[int | None, Any]]
    n_states: int  # how many states the plan's own stages have

    def expand(self, args: tuple) -> tuple:
        """The realism loop's arguments from the run's: the stage flags inserted after the step indices, and
        this run's stage states placed into the full pipeline's slots, null states elsewhere."""
        head, own, tail = args[:4], args[4:4 + self.n_states], args[4 + self.n_states:]
        states = tuple(own[j] if j is not None else null for j, null in self.slots)
        return (*head, self.on, *states, *tail)


def compile_plan(kernel, n_kernel_args: int, python: frozenset[str] = frozenset(),
                 pipeline: tuple[Stage, ...] | None = None, commands: str = "wrench",
                 shared_loop: bool = True) -> Plan:
    """The run's plan: ``kernel`` is the controller's compiled kernel (``None``: ``control`` runs in
    Python), ``python`` the names of the other stages the run hosts in Python; ``pipeline``
    defaults to the stages of :data:`PIPELINE` (as it is when called) a paper run enables;
    ``commands = "rotors"`` hands the controller the rotor commands ``(N,4)`` to write instead of
    the collective thrust (protocol v2).

    A fully compiled run whose stages are not the paper's (some realism stage on) runs the one
    shared realism loop (:func:`_realism_source`) when every stage it enables is one of
    :data:`PIPELINE` with a null state known (``shared_loop=False``: its own loop, as before);
    the paper's stages run the lean loop of exactly those stages."""
    pipeline = select(None) if pipeline is None else pipeline
    names = {s.name for s in pipeline}
    unknown = set(python) - names
    if unknown:
        raise ValueError(f"pipeline: no stage named {sorted(unknown)}")
    hosted = set(python) | ({"control"} if kernel is None else set())
    ref = None if kernel is None else _kernel_ref(kernel)
    cache = kernel is None or ref is not None
    segments: list[list[int]] = []
    parts: list[tuple[str, Any]] = []
    for i, s in enumerate(pipeline):
        if s.name in hosted:
            parts.append(("python", s.name))
        elif parts and parts[-1][0] == "compiled":
            segments[-1].append(i)
        else:
            segments.append([i])
            parts.append(("compiled", len(segments) - 1))
    factories = [_resolve(s.state) for s in pipeline if s.state]
    realism = None if hosted or not shared_loop else _realism_args(pipeline)
    if realism is not None:
        source = _realism_source(PIPELINE, ref, n_kernel_args, cache, commands)
        loaded = _load(source) if cache else _load(source, kernel)
        return Plan(pipeline, (vars(loaded) if cache else loaded[1])["run_chunk"], [], factories, realism)
    source = _source(pipeline, segments, ref, n_kernel_args, cache, commands)
    loaded = _load(source) if cache else _load(source, kernel)
    namespace = vars(loaded) if cache else loaded[1]
    if not hosted:
        return Plan(pipeline, namespace["run_chunk"], [], factories)
    parts = [(kind, namespace[f"segment_{x}"] if kind == "compiled" else x) for kind, x in parts]
    return Plan(pipeline, None, parts, factories)


def _realism_args(chosen: tuple[Stage, ...]) -> RealismArgs | None:
    """The realism loop's arguments for a run of the stages ``chosen``; ``None`` where the lean
    loop runs instead: the paper's stages (the reference, bit for bit and fastest), a pipeline with
    a stage not in :data:`PIPELINE`, or a stage whose state has no null form."""
    import numpy as np

    from quavmj.simulation.loops.null_states import null_state

    if chosen == select(None) or not set(chosen) <= set(PIPELINE):
        return None
    own = {s: j for j, s in enumerate(s for s in chosen if s.state)}
    slots: list[tuple[int | None, Any]] = []
    for s in PIPELINE:
        if not s.state:
            continue
        if s in own:
            slots.append((own[s], None))
            continue
        null = null_state(s.state)
        if null is None:
            return None
        slots.append((None, null))
    on = np.array([s.when is None or s in chosen for s in PIPELINE], dtype=np.bool_)
    return RealismArgs(on, slots, len(own))


def compile_span(kernel, n_kernel_args: int, pipeline: tuple[Stage, ...], commands: str = "wrench") -> Callable:
    """``run_span(k0, k1, head, tail, *args) -> (k, code)`` for ``pipeline`` (a run's stages, see
    :func:`select`) with ``kernel`` as its compiled ``control``: the steps from the control stage of
    step k0 to before the control stage of step k1, so that a caller can hand the state between the
    sensing and the control stage of a step to a policy and its action to the control stage. ``args``
    are the compiled loop's (``w, mj_step, m_ptr, d_ptr``, stage states, kernel arguments). The same
    stage functions as :func:`compile_plan`'s loop, in the same order; a module of its own, so that
    the runner's generated loop (and its cache entry) is untouched."""
    ref = _kernel_ref(kernel)
    cache = ref is not None
    source = _span_source(pipeline, ref, n_kernel_args, cache, commands)
    loaded = _load(source) if cache else _load(source, kernel)
    return (vars(loaded) if cache else loaded[1])["run_span"]


def run_python(plan: Plan, k0: int, k1: int, args: tuple, hosted: dict[str, Callable[[int], int | None]]) -> tuple[int, int]:
    """Steps ``[k0, k1)`` of a plan with Python-hosted stages: ``(k, code)`` as ``run_chunk``.

    ``args`` are the compiled segments' arguments after ``k`` (``w, mj_step, m_ptr, d_ptr``, the
    stage states, the kernel arguments); ``hosted[name](k)`` runs a Python-hosted stage.
    """
    calls = [(fn, True) if kind == "compiled" else (hosted[fn], False) for kind, fn in plan.parts]
    for k in range(k0, k1):
        for fn, compiled in calls:
            code = fn(k, *args) if compiled else fn(k)
            if code:
                return k, int(code)
    return k1, 0
