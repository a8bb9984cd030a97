"""Bad input, catalogued: ``quavmj`` exits 2, prints ONE pinned line on stderr and writes nothing.

Every kind of rejection the code had when this catalogue was written (scenario schema and
physics checks, the composition layer's graph / observer / constraint checks, the initial state,
``--set`` paths, CLI values, output directories, sweep files, reproduce and bench arguments), each
with the exact line it printed then. A refactor that changes a message fails here; a deliberate
improvement of a message updates its entry.

A case is ``(id, input, message)``; ``message`` is the stderr line after ``quavmj: error: ``. The
input is an argv list (after ``quavmj``), a :class:`ScenarioFile` (``quavmj run FILE ...``) or a
:class:`SweepFile` (``quavmj sweep FILE ...``). Placeholders in argv and messages:

* ``{tmp}``          the test's directory (also the working directory);
* ``{out}``          an output directory that does not exist yet;
* ``{existing_dir}`` an empty directory, ``{nonempty_dir}`` one holding ``keep.txt``, ``{a_file}``
  an empty file; ``{tmp}/finished`` a finished run's directory (its summary.json, a stale lock file).

The cases run in-process through ``quavmj.cli.main``, the function the console script calls
(``test_console_script_prints_the_same`` checks a few through a real process).

Bad input found NOT to get this treatment goes here as a strict xfail on the contract (exit 2, one
``quavmj: error:`` line, nothing written) until it is fixed and becomes a case with its message;
every such gap found so far (argparse's usage block, directories given as files, ``view`` without
a recording, safety limits <= 0) is fixed.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import pytest

import quavmj.cli

PREFIX = "quavmj: error: "


class ScenarioFile(NamedTuple):
    """``quavmj run {tmp}/bad.toml --out {out} --quiet *args`` with the file holding ``text``."""

    text: str
    args: tuple[str, ...] = ()


class SweepFile(NamedTuple):
    """``quavmj sweep {tmp}/sweep.toml --out OUT --quiet *args`` with the file holding ``text``."""

    text: str
    args: tuple[str, ...] = ()
    out: str = "{out}"


def run(*args: str) -> list[str]:
    return ["run", "--out", "{out}", "--quiet", *args]


def sets(*pairs: str) -> list[str]:
    """``quavmj run`` with one ``--set`` per pair."""
    return run(*(x for pair in pairs for x in ("--set", pair)))


CUSTOM = "graph.kind='custom'"
N3 = ("agents.n=3", "agents.offsets=[[1,-1,0],[-1,1,0],[2,-2,0]]")  # three agents, valid offsets
ONE_DISTURBANCE = '[[disturbance]]\nkind = "paper"\n'
GRID = '[[grid]]\npath = "controller.filters.eta_p"\nvalues = [0.02]\n'  # a valid sweep
RHO = '[[random]]\npath = "controller.position.rho"\n'

CASES = [
    # --- scenario values: types ---------------------------------------------------------
    ("timestep-zero", sets("physics.timestep=0"),
     "physics.timestep: must be > 0 s, got 0.0"),
    ("timestep-not-a-number", sets("physics.timestep=fast"),
     "physics.timestep: expected a number, got str 'fast'"),
    ("timestep-infinite", sets("physics.timestep=inf"),
     "physics.timestep: must be finite, got inf"),
    ("gain-is-a-bool", sets("controller.position.k1=true"),
     "controller.position.k1: expected a number, got bool True"),
    ("seed-not-an-integer", sets("seed=1.5"),
     "seed: expected an integer, got 1.5"),
    ("seed-negative", sets("seed=-1"),
     "seed: must be an integer >= 0, got -1"),
    ("seed-negative-option", run("--seed", "-1"),
     "seed: must be an integer >= 0, got -1"),
    ("seed-in-a-file-negative", ScenarioFile("seed = -3\n"),
     "seed: must be an integer >= 0, got -3"),
    ("agents-n-a-whole-float", sets("agents.n=4.0"),
     "agents.n: expected an integer, got 4.0 (write 4)"),
    ("log-every-a-whole-float", sets("output.log_every=10.0"),
     "output.log_every: expected an integer, got 10.0 (write 10)"),
    ("seed-a-whole-float-in-a-file", ScenarioFile("seed = 7.0\n"),
     "seed: expected an integer, got 7.0 (write 7)"),
    ("scenario-is-a-fifo-like-device", ["run", "/dev/null/x.toml", "--out", "{out}", "--quiet"],
     "scenario: /dev/null/x.toml: cannot read (Not a directory)"),
    ("out-a-finished-run-without-force", ["run", "--out", "{tmp}/finished", "--quiet", "--duration", "0.01"],
     "--out {tmp}/finished: directory exists (use --force to write into it)"),
    ("agents-n-not-an-integer", sets("agents.n=2.5"),
     "agents.n: expected an integer, got 2.5"),
    ("name-not-a-string", sets("name=5"),
     "name: expected a string, got int 5"),
    ("strict-not-a-bool", sets("safety.strict='yes'"),
     "safety.strict: expected true or false, got str 'yes'"),
    ("integrator-unknown", sets("physics.integrator=RK45"),
     "physics.integrator: expected one of ['RK4', 'Euler', 'implicit', 'implicitfast'], got 'RK45'"),
    ("trigger-unknown-via-set", sets("controller.trigger=sometimes"),
     "controller.trigger: expected one of ['aetm', 'fixed', 'time'], got 'sometimes'"),
    ("observer-not-a-table", sets("controller.observer_p=3"),
     "controller.observer_p: expected a table, got int 3"),
    ("offsets-not-finite", sets("agents.offsets=nan"),
     "agents.offsets: must be finite, got nan"),
    # --- scenario values: unknown keys ----------------------------------------------------
    ("unknown-top-level-key", sets("nonsense.key=1"),
     "nonsense: unknown key (known: aerodynamics, agents, airframe, constraints, controller, disturbance, duration, "
     "graph, leader, name, network, output, physics, randomize, safety, seed, sensors)"),
    ("unknown-nested-key", sets("physics.timestepp=0.001"),
     "physics.timestepp: unknown key (known: actuation, auto_wrench_above, collisions, fluid, gravity, integrator, "
     "timestep, visual_geoms)"),
    ("leader-key-of-another-kind", sets("leader.radius=2.0"),
     "leader.radius: unknown key (known: kind)"),
    # --- sensors and network (issue 16) ---------------------------------------------------
    ("sensor-latency-negative", sets("sensors.mocap.latency=-0.01"),
     "sensors.mocap.latency: must be >= 0 s, got -0.01"),
    ("sensor-noise-negative", sets("sensors.mocap.sigma_pos=-0.001"),
     "sensors.mocap.sigma_pos: must be >= 0 m, got -0.001"),
    ("link-latency-negative", sets("network.neighbours.latency=-0.005"),
     "network.neighbours.latency: must be >= 0 s, got -0.005"),
    ("link-jitter-negative", sets("network.commands.jitter=-0.001"),
     "network.commands.jitter: must be >= 0 s, got -0.001"),
    ("sensor-rate-negative", sets("sensors.imu.rate=-100"),
     "sensors.imu.rate: must be > 0 Hz, got -100.0"),
    ("neighbour-rate-zero", sets("network.neighbour_rate=0"),
     "network.neighbour_rate: must be > 0 Hz, got 0.0"),
    ("loss-above-one", sets("network.neighbours.loss.p=1.5"),
     "network.neighbours.loss.p: must lie in [0, 1], got 1.5"),
    ("loss-negative", sets("network.commands.loss.p_gb=-0.1"),
     "network.commands.loss.p_gb: must lie in [0, 1], got -0.1"),
    ("gilbert-elliott-never-leaves-bad", sets("network.neighbours.loss={kind='gilbert_elliott', p_gb=0.1, p_bg=0}"),
     "network.neighbours.loss.p_bg: is 0: the Gilbert-Elliott channel never leaves the bad state"),
    ("range-zero", sets("network.neighbours.range.max_range=0"),
     "network.neighbours.range.max_range: must be > 0 m, got 0.0"),
    ("range-negative", sets("network.neighbours.range.max_range=-5"),
     "network.neighbours.range.max_range: must be > 0 m, got -5.0"),
    ("capacity-zero", sets("network.commands.capacity=0"),
     "network.commands.capacity: must be > 0 packets/s (or left out: unlimited), got 0.0"),
    ("sensor-rate-not-dividing", sets("sensors.enabled=true", "sensors.mocap.rate=300"),
     "sensors.mocap.rate: 300.0 Hz does not divide the physics rate 1000 Hz"),
    ("neighbour-rate-above-physics", sets("network.enabled=true", "network.neighbour_rate=2000"),
     "network.neighbour_rate: 2000.0 Hz does not divide the physics rate 1000 Hz"),
    ("jitter-distribution-unknown", sets("network.neighbours.jitter_dist=gamma"),
     "network.neighbours.jitter_dist: expected one of ['none', 'uniform', 'exponential', 'halfnormal'], got 'gamma'"),
    ("command-link-unknown", sets("network.command_link=wifi"),
     "network.command_link: expected one of ['onboard', 'radio'], got 'wifi'"),
    ("command-link-with-range", sets("network.commands.range.kind=disk"),
     "network.commands.range.kind: the command channel has no range model (only latency, loss and capacity): "
     "leave it \"none\""),
    ("sensors-unknown-key", sets("sensors.gps=1"),
     "sensors.gps: unknown key (known: enabled, imu, mocap)"),
    # --- scenario values: shapes ------------------------------------------------------------
    ("inertia-wrong-shape", sets("airframe.inertia=[0.02, 0.02]"),
     "airframe.inertia: expected 3 numbers, got shape [2]"),
    ("agent-mass-wrong-shape", sets("agents.mass=[1.4, 1.4, 1.4]"),
     "agents.mass: expected shape [4] (or [] for all agents), got [3]"),
    ("agents-n-offsets-mismatch", sets("agents.n=3"),
     "agents.offsets: expected one value per agent, shape [3, 3], got [4, 3]"),
    ("offsets-one-for-all-agents", sets("agents.offsets=[1,2,3]"),
     "agents.offsets: expected one value per agent, shape [4, 3], got [3]"),
    ("init-pos-wrong-shape", sets("agents.init_pos=[[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]"),
     "agents.init_pos: expected shape [4, 3] (or [3] for all agents), got [5, 3]"),
    ("offsets-ragged", sets("agents.offsets=[[1,2],[3]]"),
     "agents.offsets: expected numbers of shape [4, 3]: setting an array element with a sequence. The requested array "
     "has an inhomogeneous shape after 1 dimensions. The detected shape was (2,) + inhomogeneous part."),
    ("leader-position-wrong-shape", sets("leader={kind='hover', position=[0,0]}"),
     "leader: position: expected 3 numbers [x, y, z], got shape (2,)"),
    # --- scenario values: physical nonsense -------------------------------------------------
    ("timestep-negative", sets("physics.timestep=-0.001"),
     "physics.timestep: must be > 0 s, got -0.001"),
    ("gravity-negative", sets("physics.gravity=-9.8"),
     "physics.gravity: must be >= 0 m/s^2, got -9.8"),
    ("mass-zero", sets("airframe.mass=0"),
     "airframe.mass: must be > 0 kg, got 0.0"),
    ("inertia-negative", sets("airframe.inertia=[0.02, -0.02, 0.03]"),
     "airframe.inertia: must be > 0 kg m^2, got [0.02, -0.02, 0.03]"),
    ("thrust-max-zero", sets("airframe.thrust_max=0"),
     "airframe.thrust_max: must be > 0 N, got 0.0"),
    ("airframe-model-unknown", sets("airframe.model='propellers'"),
     "airframe.model: expected one of ['ideal', 'rotors'], got 'propellers'"),
    ("airframe-preset-unknown", sets("airframe.model='rotors'", "airframe.preset='nope'"),
     "airframe.preset: unknown preset 'nope': expected one of paper, cf2, x2 or the path of a .toml parameter file"),
    ("airframe-preset-on-ideal", sets("airframe.preset='cf2'"),
     "airframe.preset: 'cf2' applies to model = 'rotors'; the ideal airframe takes mass, inertia, thrust_max and "
     "torque_max"),
    ("airframe-tau-negative", sets("airframe.model='rotors'", "airframe.tau_m=-0.01"),
     "airframe.tau_m: must be >= 0 s, got -0.01"),
    ("airframe-rotors-with-thrust-max", sets("airframe.model='rotors'", "airframe.thrust_max=40"),
     "airframe.thrust_max: is set by the rotors with model = 'rotors' (4 f_max and the torques of the preset's "
     "geometry); leave it out"),
    ("airframe-thrust-below-hover", sets("airframe.model='rotors'", "airframe.preset='cf2'", "airframe.mass=0.1"),
     "airframe.preset: agent 0: 4 x f_max = 0.48 N cannot lift 0.1 kg (weight 0.98 N): thrust-to-weight < 1"),
    ("aerodynamics-on-ideal", sets("aerodynamics.downwash=true"),
     "aerodynamics.downwash: needs airframe.model = 'rotors' (it acts on the rotors)"),
    ("drag-negative", sets("airframe.drag_lin=[0.1, -0.1, 0.1]"),
     "airframe.drag_lin: must be >= 0 N s/m, got [0.1, -0.1, 0.1]"),
    ("agent-mass-negative", sets("agents.mass=[1.4, 1.4, -1.0, 1.4]"),
     "agents.mass[2]: must be > 0 kg, got -1.0"),
    ("agent-inertia-zero", sets("agents.inertia=[[0.02,0.02,0.03],[0.02,0,0.03],[0.02,0.02,0.03],[0.02,0.02,0.03]]"),
     "agents.inertia[1]: must be > 0 kg m^2, got [0.02, 0.0, 0.03]"),
    ("agents-n-zero", sets("agents.n=0"),
     "agents.n: must be >= 1, got 0"),
    ("log-every-zero", sets("output.log_every=0"),
     "output.log_every: must be >= 1, got 0"),
    ("settle-negative", sets("output.settle_s=-1"),
     "output.settle_s: must be >= 0 s, got -1.0"),
    ("leader-circle-radius-zero", sets("leader.kind=circle", "leader.radius=0"),
     "leader: radius: must be > 0 m, got 0.0"),
    ("leader-negative-frequency", sets("leader={kind='parametric', const=[0,0,1], terms=[{amp=[1,0,0], freq=-1.0}]}"),
     "leader.terms[0]: freq: must be >= 0 rad/s, got -1.0"),
    ("strong-disturbance-not-finite", sets("disturbance=[{kind='strong', scale=nan}]"),
     "disturbance[0].scale: must be finite, got nan"),
    ("safety-envelope-zero", sets("safety.max_speed=0", "duration=0.01"),
     "safety.max_speed: must be > 0 m/s, got 0.0"),
    ("safety-envelope-negative", sets("safety.max_distance=-1", "duration=0.01"),
     "safety.max_distance: must be > 0 m, got -1.0"),
    # --- duration and timestep --------------------------------------------------------------
    ("duration-not-a-multiple-of-timestep", run("--duration", "1.0001"),
     "duration: 1.0001 s is not a multiple of physics.timestep = 0.001 s"),
    ("duration-zero", run("--duration", "0"),
     "duration: must be > 0 s, got 0.0"),
    ("duration-negative", run("--duration", "-1"),
     "duration: must be > 0 s, got -1.0"),
    ("duration-nan", run("--duration", "nan"),
     "duration: must be finite, got nan"),
    # --- disturbances -----------------------------------------------------------------------
    ("disturbance-not-an-array", sets("disturbance.kind=paper"),
     "disturbance: expected an array, got table {'kind': 'paper'}"),
    ("disturbance-kind-unknown", sets("disturbance=[{kind='tornado'}]"),
     "disturbance[0].kind: expected one of ['constant_wind', 'dryden', 'paper', 'sinusoids', 'strong'], got "
     "'tornado'"),
    ("wind-without-drag", sets("disturbance=[{kind='constant_wind'}]"),
     "disturbance[0]: wind acts through drag, but airframe.drag_lin and airframe.drag_quad are zero: set e.g. "
     "airframe.drag_lin = [0.25, 0.25, 0.1] and airframe.drag_quad = [0.03, 0.03, 0.06] (a 1.4 kg, 450 mm quad: "
     "quavmj.physics.wind.DragModel)"),
    ("sinusoid-wrong-shape", sets("disturbance=[{kind='sinusoids', a1=[1, 2]}]"),
     "disturbance[0]: Sinusoids.a1: expected shape (4, 3), got (2,)"),
    ("paper-disturbance-with-3-agents", sets(*N3, "graph.kind=chain"),
     "disturbance[0]: the paper's table has 4 agents, the scenario has 3: use {kind = \"sinusoids\", "
     "a1 = [0.95, 1.225, 1.2], w1 = [0.3, 0.275, 0.425], a2 = [1.225, 1.15, 1.2], w2 = [0.375, 0.175, 0.25]} "
     "(the paper's table averaged per axis, the same for every agent; a sinusoids table without amplitudes flies "
     "no disturbance)"),
    # --- graph ------------------------------------------------------------------------------
    ("paper-graph-with-3-agents", sets(*N3, "disturbance=[]"),
     'graph.kind: the paper graph has 4 agents, the scenario has 3: use "tree" (binary, rooted at agent 0), '
     '"chain" or "custom"'),
    ("custom-graph-without-arrays", sets(CUSTOM),
     'graph: kind = "custom" needs adjacency and pinning'),
    ("graph-no-spanning-tree", sets(CUSTOM, "graph.adjacency=[[0,0,0,0],[0,0,0,0],[0,0,0,0],[0,0,0,0]]",
                                    "graph.pinning=[1,1,1,0]"),
     "graph: no spanning tree rooted at the leader (Assumption 3); agents [3] cannot receive the leader's "
     "state"),
    ("graph-cycle", sets(CUSTOM, "graph.adjacency=[[0,1,0,0],[1,0,0,0],[0,0,0,0],[0,0,0,0]]",
                         "graph.pinning=[1,1,1,1]"),
     "graph: cycle through agents [0, 1]; controllers/README.md §4: graphs with cycles make the formation oscillate (use a "
     "directed acyclic graph) or set allow_cycles=True"),
    ("graph-self-loop", sets(CUSTOM, "graph.adjacency=[[1,0,0,0],[0,0,0,0],[0,0,0,0],[0,0,0,0]]",
                             "graph.pinning=[1,1,1,1]"),
     "graph.adjacency: self-loop a_ii for agent 0"),
    ("graph-negative-weight", sets(CUSTOM, "graph.adjacency=[[0,0,0,0],[-1,0,0,0],[0,0,0,0],[0,0,0,0]]",
                                   "graph.pinning=[1,1,1,1]"),
     "graph.adjacency: entry for agent 1 must be finite and ≥ 0"),
    ("graph-adjacency-wrong-shape", sets(CUSTOM, "graph.adjacency=[[0,0],[0,0]]", "graph.pinning=[1,1,1,1]"),
     "graph.adjacency: expected shape [4, 4], got [2, 2]"),
    ("graph-pinning-wrong-shape", sets(CUSTOM, "graph.adjacency=[[0,0,0,0],[1,0,0,0],[0,1,0,0],[0,0,1,0]]",
                                       "graph.pinning=[1,0]"),
     "graph.pinning: expected shape [4], got [2]"),
    # --- controller -------------------------------------------------------------------------
    ("observer-p-not-hurwitz", sets("controller.observer_p.gamma=[1, 1, 1.5]"),
     "controller: observer_p.gamma: gains (1.0, 1.0, 1.5) for agent 0 are not Hurwitz (s³+γ₁s²+γ₂s+γ₃ needs γ₁γ₂ > "
     "γ₃; roots [(-1.204+0j), (0.102+1.111j), (0.102-1.111j)] at ε=1); set allow_non_hurwitz=True to run them anyway"),
    ("observer-att-not-hurwitz", sets("controller.observer_att.gamma=[1, 1, 5]"),
     "controller: observer_att.gamma: gains (1.0, 1.0, 5.0) for agent 0 are not Hurwitz (s³+γ₁s²+γ₂s+γ₃ needs γ₁γ₂ "
     "> γ₃; roots [(-1.881+0j), (0.441+1.57j), (0.441-1.57j)] at ε=1); set allow_non_hurwitz=True to run them anyway"),
    ("trigger-chi-zero", sets("controller.trigger_p.chi=0"),
     "controller: trigger_p.chi: value np.float64(0.0) for agent 0 must be > 0"),
    ("filter-faster-than-timestep", sets("controller.filters.eta_p=0.0001"),
     "controller: filters.eta_p: value np.float64(0.0001) for agent 0, axis 0 must be ≥ 0.001"),
    ("tilt-max-too-large", sets("controller.guards.tilt_max=1.6"),
     "controller: guards.tilt_max: agent 0 must be < π/2"),
    ("controller-missing-protocol-member", sets("controller.kind='incomplete_controller:NoLayout'"),
     "controller.kind: 'incomplete_controller:NoLayout' does not implement the controller protocol (no signal_layout; "
     "see quavmj.controllers.interface)"),
    # --- constraints and the initial state --------------------------------------------------
    ("constraint-wrong-shape", sets("constraints.velocity.upper.const=[1, 2]"),
     "constraints.velocity.upper.const: shape (2,) does not broadcast to (4, 3)"),
    ("constraint-bounds-inverted", sets("constraints.attitude.upper.const=[-0.1,-0.1,-0.1]"),
     "initial state: outside constraint group att1 for agent 0, axis roll: 0 not in (0, -0.1)"),
    ("init-pos-outside-constraint", sets("agents.init_pos=[[1,-1,0],[-1,1,0],[2,-2,0],[-2,2,5]]"),
     "initial state: outside constraint group p1 for agent 3, axis z: 5 not in (-2, 2)"),
    ("init-vel-outside-constraint", sets("agents.init_vel=[[0,0,0],[6,0,0],[0,0,0],[0,0,0]]"),
     "initial state: outside constraint group p2 for agent 1, axis vx: 6 not in (-4, 4)"),
    ("init-euler-outside-constraint", sets("agents.init_euler=[[0,0,0],[0,0,0],[0.7,0,0],[0,0,0]]"),
     "initial state: outside constraint group att1 for agent 2, axis roll: 0.7 not in (-0.523599, "
     "0.523599)"),
    # --- --set ------------------------------------------------------------------------------
    ("set-without-equals", sets("physics.timestep"),
     "--set 'physics.timestep': expected key.path=value"),
    ("set-empty-key", sets("=1"),
     "--set '=1': expected key.path=value"),
    ("set-through-a-number", sets("physics.timestep=0.001", "physics.timestep.x=1"),
     "physics.timestep.x: parent is not a table"),
    ("set-list-index-out-of-range", ScenarioFile(ONE_DISTURBANCE, ("--set", "disturbance.3.scale=2")),
     "disturbance.3: no such list entry (length 1)"),
    ("set-list-index-not-a-number", ScenarioFile(ONE_DISTURBANCE, ("--set", "disturbance.first.scale=2")),
     "disturbance.first: no such list entry (length 1)"),
    # --- scenario files ---------------------------------------------------------------------
    ("scenario-file-missing", run("{tmp}/nosuch.toml"),
     "scenario: no such file: {tmp}/nosuch.toml"),
    ("builtin-unknown", run("nosuch"),
     "scenario: no such file or built-in: 'nosuch' (built-ins: paper, hover)"),
    ("builtin-mistyped", run("papr"),
     "scenario: no such file or built-in: 'papr' (built-ins: paper, hover; did you mean 'paper'?)"),
    ("scenario-is-a-directory", run("{tmp}"),
     "scenario: {tmp}: is a directory, not a TOML file"),
    ("scenario-malformed-toml", ScenarioFile("[physics\ntimestep = 0.001\n"),
     "scenario: {tmp}/bad.toml: malformed TOML: Expected ']' at the end of a table declaration (at line 1, column 9)"),
    ("scenario-not-utf8", ScenarioFile("\udcff\udcfe bad"),
     "scenario: {tmp}/bad.toml: not UTF-8 text (TOML files are): 'utf-8' codec can't decode byte 0xff in position 0: "
     "invalid start byte"),
    ("scenario-table-is-a-number", ScenarioFile("physics = 3\n"),
     "physics: expected a table, got int 3"),
    ("scenario-unknown-key", ScenarioFile("[physics]\ntimestep = 0.001\nsubsteps = 4\n"),
     "physics.substeps: unknown key (known: actuation, auto_wrench_above, collisions, fluid, gravity, integrator, "
     "timestep, visual_geoms)"),
    # --- output directory -------------------------------------------------------------------
    ("out-exists-without-force", ["run", "--out", "{existing_dir}", "--quiet", "--duration", "0.01"],
     "--out {tmp}/existing: directory exists (use --force to write into it)"),
    ("out-is-a-file", ["run", "--out", "{a_file}", "--quiet", "--duration", "0.01"],
     "--out {tmp}/file: exists and is not a directory"),
    ("out-under-a-file", ["run", "--out", "{a_file}/run", "--quiet", "--duration", "0.01"],
     "--out {tmp}/file/run: {tmp}/file is not a directory"),
    # --- quavmj sweep: the file -------------------------------------------------------------
    ("sweep-malformed-toml", SweepFile("[[grid]\n"),
     "sweep: {tmp}/sweep.toml: malformed TOML: Expected ']]' at the end of an array declaration (at line 1, column "
     "7)"),
    ("sweep-file-missing", ["sweep", "{tmp}/nosuch.toml", "--out", "{out}", "--quiet"],
     "sweep: no such file: {tmp}/nosuch.toml"),
    ("sweep-file-is-a-directory", ["sweep", "{tmp}", "--out", "{out}", "--quiet"],
     "sweep: {tmp}: is a directory, not a TOML file"),
    ("sweep-unknown-key", SweepFile("gird = []\n"),
     "gird: unknown key (allowed: base, base_overrides, count, duration, grid, metrics, name, random, sample_seed, "
     "seeds)"),
    ("sweep-name-not-a-string", SweepFile("name = 3\n"),
     "name: expected a string, got integer"),
    ("sweep-base-missing", SweepFile('base = "no_such.toml"\n'),
     "base: no such scenario file: {tmp}/no_such.toml (built-ins: paper, hover)"),
    ("sweep-base-is-a-directory", SweepFile('base = "existing"\n'),
     "base: {tmp}/existing: is a directory, not a TOML file"),
    ("sweep-base-not-a-string", SweepFile("base = 3\n"),
     "base: expected a built-in name or a scenario path, got integer"),
    ("sweep-base-overrides-not-a-table", SweepFile("base_overrides = 3\n"),
     "base_overrides: expected a table of key paths, got integer"),
    ("sweep-base-overrides-unknown-key", SweepFile('[base_overrides]\n"controller.filters.eta_x" = 1.0\n'),
     "base_overrides: controller.filters.eta_x: unknown key (known: eta_att1, eta_att2, eta_p)"),
    ("sweep-duration-negative", SweepFile("duration = -1.0\n"),
     "duration: must be > 0 s, got -1.0"),
    ("sweep-seeds-not-an-array", SweepFile("seeds = 3\n"),
     "seeds: expected an array of integers, got integer"),
    ("sweep-seeds-empty", SweepFile("seeds = []\n"),
     "seeds: empty"),
    ("sweep-seed-not-an-integer", SweepFile("seeds = [0, 1.5]\n"),
     "seeds[1]: expected an integer, got float"),
    ("sweep-count-a-string", SweepFile('count = "3"\n'),
     "count: expected an integer, got string"),
    ("sweep-count-zero", SweepFile("count = 0\n"),
     "count: must be >= 1, got 0"),
    ("sweep-sample-seed-negative", SweepFile("sample_seed = -1\n" + RHO + "low = 0\nhigh = 1\n"),
     "sample_seed: must be an integer >= 0, got -1"),
    ("sweep-metrics-not-strings", SweepFile("metrics = [1]\n"),
     "metrics: expected an array of metric names"),
    ("sweep-metrics-empty", SweepFile("metrics = []\n"),
     "metrics: empty"),
    ("sweep-metric-unknown", SweepFile('metrics = ["max_track_err.agent9"]\n'),
     "metrics[0]: unknown metric 'max_track_err.agent9' (e.g. constraints_held, saturated, sim_s, wall_s, ...)"),
    # --- quavmj sweep: [[grid]] -------------------------------------------------------------
    ("sweep-grid-not-tables", SweepFile("grid = 3\n"),
     "grid: expected an array of tables ([[grid]]), got integer"),
    ("sweep-grid-entry-not-a-table", SweepFile("grid = [3]\n"),
     "grid[0]: expected a table, got integer"),
    ("sweep-grid-unknown-key", SweepFile('[[grid]]\npath = "seed"\nvalues = [1]\nstep = 2\n'),
     "grid[0].step: unknown key (allowed: name, path, values)"),
    ("sweep-grid-path-missing", SweepFile("[[grid]]\nvalues = [1]\n"),
     "grid[0].path: missing"),
    ("sweep-grid-path-empty", SweepFile("[[grid]]\npath = []\nvalues = [1]\n"),
     "grid[0].path: expected a key path string or a non-empty array of them"),
    ("sweep-grid-name-not-a-string", SweepFile('[[grid]]\npath = "seed"\nvalues = [1]\nname = 3\n'),
     "grid[0].name: expected a string, got integer"),
    ("sweep-grid-values-empty", SweepFile('[[grid]]\npath = "controller.filters.eta_p"\nvalues = []\n'),
     "grid[0].values: empty"),
    ("sweep-grid-values-not-an-array", SweepFile('[[grid]]\npath = "controller.filters.eta_p"\nvalues = 0.1\n'),
     "grid[0].values: expected an array, got float"),
    ("sweep-grid-unknown-path", SweepFile('[[grid]]\npath = "controller.filters.eta_q"\nvalues = [0.1]\n'),
     "grid[0].values[0]: controller.filters.eta_q: unknown key (known: eta_att1, eta_att2, eta_p)"),
    ("sweep-grid-bad-value", SweepFile('[[grid]]\npath = "controller.filters.eta_p"\nvalues = [0.1, "fast"]\n'),
     "grid[0].values[1]: controller.filters.eta_p: expected a number, got str 'fast'"),
    ("sweep-grid-zip-arity", SweepFile('[[grid]]\npath = ["seed", "duration"]\nvalues = [[1, 2.0], [3]]\n'),
     "grid[0].values[1]: expected an array of 2 values (one per path)"),
    # --- quavmj sweep: [[random]] -----------------------------------------------------------
    ("sweep-random-unknown-key", SweepFile(RHO + "low = 0\nhigh = 1\nsize = 3\n"),
     "random[0].size: unknown key (allowed: dist, high, low, mean, mode, path, shape, std)"),
    ("sweep-random-path-missing", SweepFile("[[random]]\nlow = 0\nhigh = 1\n"),
     "random[0].path: missing"),
    ("sweep-random-unknown-path", SweepFile('[[random]]\npath = "controller.position.rhoo"\nlow = 0\nhigh = 1\n'),
     "random[0].path: controller.position.rhoo: unknown key (known: beta1, beta2, chibar, delta_c, delta_d, "
     "delta_k, k1, k2, rho)"),
    ("sweep-random-dist-unknown", SweepFile(RHO + 'dist = "cauchy"\nlow = 0\nhigh = 1\n'),
     "random[0].dist: expected one of uniform, normal, lognormal, got 'cauchy'"),
    ("sweep-random-parameter-of-another-dist", SweepFile(RHO + 'dist = "normal"\nlow = 0\nhigh = 1\n'),
     "random[0].low: not a parameter of dist = 'normal' (use mean, std)"),
    ("sweep-random-high-missing", SweepFile(RHO + "low = 0\n"),
     "random[0].high: missing (dist = 'uniform' needs low and high)"),
    ("sweep-random-high-below-low", SweepFile(RHO + "low = 1\nhigh = 0\n"),
     "random[0].high: must be >= low = 1, got 0"),
    ("sweep-random-std-negative", SweepFile(RHO + 'dist = "normal"\nmean = 0\nstd = -1\n'),
     "random[0].std: must be >= 0, got -1"),
    ("sweep-random-shape-not-positive", SweepFile(RHO + "low = 0\nhigh = 1\nshape = [0]\n"),
     "random[0].shape: expected an array of positive integers (e.g. [4, 3]; [] for a scalar)"),
    ("sweep-random-mode-unknown", SweepFile(RHO + 'low = 0\nhigh = 1\nmode = "times"\n'),
     "random[0].mode: expected one of set, scale, add, got 'times'"),
    ("sweep-random-scale-of-a-missing-key",
     SweepFile('[[random]]\npath = "agents.init_pos"\nlow = 0\nhigh = 1\nmode = "scale"\n'),
     "random[0].path: agents.init_pos: no such key in the base scenario (mode = scale/add needs a value to act on)"),
    ("sweep-random-scale-shape-mismatch",
     SweepFile('[[random]]\npath = "airframe.inertia"\nlow = 0.9\nhigh = 1.1\nshape = [2]\nmode = "scale"\n'),
     "random[0].path: airframe.inertia: shape [2] does not fit the base value's [3]"),
    # --- quavmj sweep: options and the output directory -------------------------------------
    ("sweep-workers-zero", SweepFile(GRID, ("--workers", "0")),
     "--workers: must be >= 1, got 0"),
    ("sweep-limit-zero", SweepFile(GRID, ("--limit", "0")),
     "--limit: must be >= 1, got 0"),
    ("sweep-duration-option-negative", SweepFile(GRID, ("--duration", "-1")),
     "duration: must be > 0 s, got -1.0"),
    ("sweep-out-not-a-sweep-directory", SweepFile(GRID, out="{nonempty_dir}"),
     "--out {tmp}/nonempty: not empty and not a sweep directory (no sweep.toml)"),
    ("sweep-out-is-a-file", SweepFile(GRID, out="{a_file}"),
     "--out {tmp}/file: exists and is not a directory"),
    # --- quavmj reproduce / bench -----------------------------------------------------------
    ("reproduce-duration-negative", ["reproduce", "--out", "{out}", "--quiet", "--duration", "-1"],
     "duration: must be > 0 s, got -1.0"),
    ("reproduce-duration-not-a-multiple", ["reproduce", "--out", "{out}", "--quiet", "--duration", "1.0001"],
     "duration: 1.0001 s is not a multiple of physics.timestep = 0.001 s"),
    ("reproduce-workers-zero", ["reproduce", "--out", "{out}", "--quiet", "--workers", "0"],
     "workers: must be an integer >= 1, got 0"),
    ("reproduce-out-exists-without-force", ["reproduce", "--out", "{nonempty_dir}", "--quiet", "--duration", "0.01"],
     "--out {tmp}/nonempty: directory exists (use --force to write into it)"),
    ("bench-sizes-zero", ["bench", "--sizes", "0", "--quiet"],
     "--sizes: every N must be >= 1, got [0]"),
    ("bench-repeats-zero", ["bench", "--repeats", "0", "--quiet"],
     "--repeats: must be >= 1, got 0"),
    # --- quavmj view ------------------------------------------------------------------------
    ("view-missing-directory", ["view", "{tmp}/nosuch"],
     "view: no such directory: {tmp}/nosuch"),
    ("view-directory-without-recording", ["view", "{existing_dir}"],
     "view: no recording at {tmp}/existing/recording.rrd (run with --record)"),
    # --- the command line itself (argparse: one line, no usage block) ------------------------
    ("argparse-bad-choice", run("--trigger", "sometimes"),
     "argument --trigger: invalid choice: 'sometimes' (choose from 'aetm', 'fixed', 'time'); see quavmj run --help"),
    ("argparse-bad-float", run("--duration", "abc"),
     "argument --duration: invalid float value: 'abc'; see quavmj run --help"),
    ("argparse-bad-int", run("--seed", "abc"),
     "argument --seed: invalid int value: 'abc'; see quavmj run --help"),
    ("argparse-unknown-option", run("--nonsense"),
     "unrecognized arguments: --nonsense; see quavmj --help"),
    ("argparse-missing-required-option", ["sweep", "{tmp}/sweep.toml"],
     "the following arguments are required: --out; see quavmj sweep --help"),
]

BY_ID = {case_id: (case_input, message) for case_id, case_input, message in CASES}


# --------------------------------------------------------------------------------------------


def _setup(tmp_path: Path, case_input) -> list[str]:
    """Create the placeholder files and the input file; the argv with every placeholder filled."""
    (tmp_path / "existing").mkdir()
    (tmp_path / "nonempty").mkdir()
    (tmp_path / "nonempty" / "keep.txt").write_text("keep")
    (tmp_path / "file").write_text("")
    (tmp_path / "finished").mkdir()  # a finished run's directory (and a later run's stale lock file)
    (tmp_path / "finished" / "summary.json").write_text("{}")
    (tmp_path / "finished" / ".quavmj-run.lock").write_text("")
    if isinstance(case_input, ScenarioFile):
        (tmp_path / "bad.toml").write_bytes(case_input.text.encode("utf-8", "surrogateescape"))
        argv = ["run", "{tmp}/bad.toml", "--out", "{out}", "--quiet", *case_input.args]
    elif isinstance(case_input, SweepFile):
        (tmp_path / "sweep.toml").write_bytes(case_input.text.encode("utf-8", "surrogateescape"))
        argv = ["sweep", "{tmp}/sweep.toml", "--out", case_input.out, "--quiet", *case_input.args]
    else:
        argv = list(case_input)
    places = {"{out}": "{tmp}/out", "{existing_dir}": "{tmp}/existing", "{nonempty_dir}": "{tmp}/nonempty",
              "{a_file}": "{tmp}/file"}
    filled = []
    for arg in argv:
        for key, value in places.items():
            arg = arg.replace(key, value)
        filled.append(arg.replace("{tmp}", str(tmp_path)))
    return filled


def _tree(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its content (None for a directory)."""
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None) for p in sorted(root.rglob("*"))}


def _assert_nothing_written(tmp_path: Path, before: dict[str, bytes | None]) -> None:
    after = _tree(tmp_path)
    if after.get("out", b"") is None and not any(k.startswith("out/") for k in after):
        del after["out"]  # an empty output directory is allowed
    assert after == before, sorted(set(after) ^ set(before))


def _main(argv: list[str]) -> int:
    try:
        return quavmj.cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        return exc.code


def test_catalogue_ids_are_unique():
    assert len(BY_ID) == len(CASES)


@pytest.mark.parametrize("case_input, message", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_exits_2_with_its_pinned_line_and_writes_nothing(case_input, message, tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    argv = _setup(tmp_path, case_input)
    before = _tree(tmp_path)
    code = _main(argv)
    out, err = capfd.readouterr()
    assert code == 2, err
    assert err.replace(str(tmp_path), "{tmp}") == PREFIX + message + "\n"
    assert out == ""
    _assert_nothing_written(tmp_path, before)


@pytest.mark.parametrize("case_id", ["unknown-top-level-key", "graph-no-spanning-tree", "sweep-grid-values-empty"])
def test_console_script_prints_the_same(case_id, tmp_path):
    """The in-process calls above see what a user sees: the same line from a real process."""
    case_input, message = BY_ID[case_id]
    argv = _setup(tmp_path, case_input)
    before = _tree(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "quavmj.cli", *argv], capture_output=True, text=True, cwd=tmp_path,
                          timeout=600)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.replace(str(tmp_path), "{tmp}") == PREFIX + message + "\n"
    assert proc.stdout == ""
    _assert_nothing_written(tmp_path, before)
