"""One episode of a scenario driven by a policy: the runner's pipeline, stepped between decisions.

The run is composed by the runner (``quavmj.simulation.prepared.prepare``) with an
:class:`~quavmj.envs.actions.controller.ActionController` in the controller's place, so every stage
(sensors, network, disturbances, aerodynamics, separation, actuation, log, ``mj_step``) is the one a
``quavmj run`` executes. Between two decisions the pipeline runs from the control stage of step k0
to just before the control stage of step k1 = k0 + K, one compiled call
(``quavmj.simulation.pipeline.compile_span``): the observation handed to the policy is the state
the control stage of step k1 would be given. The disturbances are precomputed in the runner's
chunks (``CHUNK`` steps), so that an episode draws exactly what a run of the same scenario draws.
Both environments (gymnasium and PettingZoo) wrap this class.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from quavmj.config.scenario import Scenario, load_scenario, scenario_table
from quavmj.config.schema import ConfigError
from quavmj.controllers.constraints import GROUPS
from quavmj.envs.actions.controller import ActionController
from quavmj.envs.actions.inner_loops import TrackingController
from quavmj.envs.actions.types import Limits, check_action_type, typed_map
from quavmj.envs.randomize import ResetRanges, check_randomize, draw
from quavmj.envs.reward import RewardWeights, reward
from quavmj.envs.spaces import ActionMap, Observer, check_action, observation_bounds, others_index, received_view
from quavmj.physics import wrench_callback
from quavmj.physics.mjlib import pointers
from quavmj.physics.scene import euler_to_quat
from quavmj.simulation import controller_binding as binding_view
from quavmj.simulation import envelope, pipeline, prepared, warmup
from quavmj.simulation.compose import build_constraints, build_graph
from quavmj.simulation.stages.core import read_state

__all__ = ["EnvConfig", "Episode", "StepOutcome", "LOGGED_INFO"]

#: The logged quantities an ``info`` carries after the first decision (the log's last row of the decision).
LOGGED_INFO = ("pos", "vel", "quat", "euler", "omega", "thrust", "torque", "dist_true_p", "dist_true_att")


@dataclass(frozen=True)
class EnvConfig:
    """What the environment adds to a scenario.

    Attributes:
        control_period: seconds between two actions (a multiple of ``physics.timestep``); the action is
            held over its ``K = control_period / h`` physics steps.
        reward: the weights of :func:`quavmj.envs.reward.reward`.
        terminate_on_violation: a constraint margin below zero ends the episode (``"constraint"``).
        collision_distance: two agents closer than this [m] end the episode (``"collision"``); ``None``:
            twice the airframe preset's collision radius.
        action_units: ``"normalised"`` ([−1, 1] onto the airframe's limits) or ``"physical"`` (N, N·m):
            :class:`~quavmj.envs.spaces.ActionMap`.
        action_type: ``None`` (today's map), ``"wrench"``, ``"rotors"``, ``"attitude"`` or ``"velocity"``:
            :mod:`quavmj.envs.actions.types`.
        reset_ranges: the initial errors and disturbance phases ``reset`` draws from its seed
            (:class:`~quavmj.envs.randomize.ResetRanges`); ``None``: the scenario's own initial state.
        randomize: ``{name: (low, high)}`` drawn per episode (:mod:`quavmj.envs.randomize`), with the
            scenario's ``[randomize]`` table (``quavmj.config.tables.randomize``): an entry here replaces
            the table's of the same name.
    """

    control_period: float = 0.01
    reward: RewardWeights = field(default_factory=RewardWeights)
    terminate_on_violation: bool = True
    collision_distance: float | None = None
    action_units: str = "normalised"
    action_type: str | None = None
    reset_ranges: ResetRanges | None = None
    randomize: dict | None = None


def _serveable(sc: Scenario, cfg: EnvConfig) -> int:
    """K (physics steps per action), or a one-line ConfigError for what an environment cannot serve."""
    kind = getattr(sc.controller, "kind", "formation")
    if kind != "formation":
        raise ConfigError("controller.kind", f"{kind!r}: in an environment the policy is the controller; "
                          "remove the [controller] kind (use quavmj run to fly a controller)")
    if sc.output.record:
        raise ConfigError("output.record", "an environment writes no run directory: record with quavmj run")
    h = sc.physics.timestep
    p = cfg.control_period
    if not (isinstance(p, (int, float)) and np.isfinite(p) and p > 0):
        raise ConfigError("control_period", f"must be a number > 0 s, got {p!r}")
    k = int(round(p / h))
    if k < 1 or abs(p / h - k) > 1e-9 * max(1.0, p / h):
        raise ConfigError("control_period", f"{p} s is not a multiple of the physics step {h} s")
    if cfg.action_units not in ("normalised", "physical"):
        raise ConfigError("action_units", f"must be 'normalised' or 'physical', got {cfg.action_units!r}")
    if cfg.collision_distance is not None and not (np.isfinite(cfg.collision_distance) and cfg.collision_distance >= 0):
        raise ConfigError("collision_distance", f"must be a number >= 0 m, got {cfg.collision_distance!r}")
    check_action_type(cfg.action_type, sc.airframe.model)
    if cfg.reset_ranges is not None and not isinstance(cfg.reset_ranges, ResetRanges):
        raise ConfigError("reset_ranges", f"must be a ResetRanges or None, got {cfg.reset_ranges!r}")
    return k


@dataclass
class StepOutcome:
    """What one decision produced, for both environments."""

    obs: np.ndarray  # (N, D)
    rewards: np.ndarray  # (N,)
    terminated: bool
    truncated: bool
    info: dict


class Episode:
    """A scenario stepped by a policy (see the module docstring).

    Args:
        scenario: a Scenario, a built-in name, a TOML path or a table; ``overrides`` as ``quavmj run --set``.
        config: the environment's own settings.
    """

    def __init__(self, scenario="paper", overrides: dict | None = None, config: EnvConfig | None = None) -> None:
        self.config = config if config is not None else EnvConfig()
        # every step logged: an env step's info is the state of its last physics step, not of a log row before it
        self.base = load_scenario(load_scenario(scenario, overrides), {"output.log_every": 1})
        self.K = _serveable(self.base, self.config)
        self.n = self.base.n
        af = self.base.airframe
        has_drag = bool((np.asarray(af.drag_lin) > 0).any() or (np.asarray(af.drag_quad) > 0).any())
        self.randomize = check_randomize(self.config.randomize, af.model, has_drag, self.base.randomize.ranges())
        self.action_type = self.config.action_type
        if self.action_type is None:  # today's: the airframe's own commands
            self.commands = "rotors" if self.base.airframe.model == "rotors" else "wrench"
        else:
            self.commands = "rotors" if self.action_type == "rotors" else "wrench"
        self.run = None
        self.tilt_max = None
        self._build(self.base)  # spaces need a run's limits and leader; reset() builds the episode's own
        w = self.run.w
        thrust_max, torque_max = w.thrust_max.copy(), w.torque_max.copy()
        f_max = self.base.airframe.rotors().f_max if self.base.airframe.model == "rotors" else None
        nominal = binding_view.airframe(w, self.base)
        self.nominal = {"mass": np.array(nominal.mass, float), "inertia": np.array(nominal.inertia, float)}
        self.init_state = {"pos": w.pos.copy(), "vel": w.vel.copy(), "euler": w.euler.copy()}
        self.disturbance_table = list(scenario_table(self.base).get("disturbance", []))
        if self.action_type is None:
            self.actions = ActionMap.for_airframe(self.commands, self.config.action_units, thrust_max, torque_max,
                                                  f_max)
        else:
            limits = Limits(self.lo, self.hi, self.base.safety, self.nominal["mass"], float(nominal.gravity),
                            thrust_max)
            self.limits = limits
            self.tilt_max = float(limits.tilt_max.min())
            self.actions = typed_map(self.action_type, self.config.action_units, self.nominal["mass"],
                                     float(nominal.gravity), thrust_max, torque_max, f_max, limits)
        self.low_action, self.high_action = self.actions.low, self.actions.high
        self.others = others_index(self.n)
        self.high = observation_bounds(self.n, self.base.safety, w.offsets, w.leader_vel, w.leader_acc)
        radius = self.base.airframe.rotors().collision_radius
        self.collision_distance = (2.0 * radius if self.config.collision_distance is None
                                   else float(self.config.collision_distance))
        self.steps_total = self.base.steps
        self.done = True

    # ------------------------------------------------------------------------------------------

    def _build(self, sc: Scenario) -> None:
        self.sc = sc
        # with the network on, the policy hears its graph in-neighbours over it (as a controller would)
        in_edges = build_graph(sc).csr()[:2] if sc.network.enabled else None
        if self.action_type in ("attitude", "velocity"):  # tracked at the physics rate (the first build: no limits yet)
            ctrl = TrackingController(sc.n, self.action_type, self.tilt_max or 0.5, in_edges)
        else:
            ctrl = ActionController(sc.n, self.config.control_period, self.commands, in_edges)
        r = prepared.prepare(sc, ctrl, None)
        if r.per_step_disturbance:  # a Python-evaluated disturbance has no place in the compiled span
            raise ConfigError("disturbance", "a per-step Python disturbance cannot drive an environment")
        self.run, self.ctrl = r, ctrl
        ch = getattr(ctrl, "neighbour_channel", None)
        self.received = None if ch is None else received_view(ch.indptr, ch.indices, ch.pos, ch.vel)
        self.span = pipeline.compile_span(ctrl.kernel, len(r.kernel_args), r.plan.pipeline, self.commands)
        # the constraint bounds at every decision (and the last step), as the run's metrics evaluate them
        ks = np.r_[np.arange(0, sc.steps, self.K), sc.steps]
        t = ks * sc.physics.timestep
        self.bounds_k = ks
        bounds = build_constraints(sc).evaluate(t, r.w.leader_pos[ks], sc.n)
        self.lo = np.stack([bounds[g][0] for g in GROUPS], axis=2)  # (decisions, N, 4, 3)
        self.hi = np.stack([bounds[g][1] for g in GROUPS], axis=2)

    def reset(self, seed: int | None) -> tuple[np.ndarray, dict]:
        """A new episode of the scenario with ``seed`` (every random draw of the run, and the reset's and
        domain randomisation's draws: :mod:`quavmj.envs.randomize`) or its own seed."""
        sc = self.base if seed is None else dataclasses.replace(self.base, seed=int(seed))
        # the first reset compiles the span (tens of seconds, once): say so before it starts
        with warmup.announce():
            return self._reset(sc)

    def _reset(self, sc: Scenario) -> tuple[np.ndarray, dict]:
        drawn = None
        if self.config.reset_ranges is not None or self.randomize:
            drawn = draw(sc.seed, self.config.reset_ranges, self.randomize, self.init_state, self.nominal,
                         self.disturbance_table)
            sc = load_scenario(sc, drawn.overrides)
            # the scene is composed for the scenario's own initial state (a composed scene is cached by
            # its configuration, and composing one costs ~0.2 s); the drawn state is set in it below
            ag = self.base.agents
            self._build(dataclasses.replace(sc, agents=dataclasses.replace(
                sc.agents, init_pos=ag.init_pos, init_vel=ag.init_vel, init_euler=ag.init_euler)))
            self.sc = sc
            if self.config.reset_ranges is not None:
                self._set_initial_state(drawn.overrides)
        else:
            self._build(sc)
        r = self.run
        self.observer = Observer(r.w.offsets, self.high, self.others, self.received)
        if r.scene.wrench_mode:
            wrench_callback.install()
        self.m_ptr, self.d_ptr = pointers(r.scene.model, r.scene.data)
        self.k = 0
        self.chunk_end = 0
        self.clipped_actions = 0
        self._refill(0)
        code = self._span(0, 0, True, True)
        self.done = False
        obs, parts = self._observe(0)
        info = self._info(0, parts, code, "")
        if drawn is not None:
            info["randomized"] = drawn.values
        if code:
            self.done = True
        return obs, info

    def _set_initial_state(self, over: dict) -> None:
        """The drawn initial state in the built run: what a scene composed for it starts from (its qpos0
        and qvel0, ``quavmj.physics.scene.build_scene``), then the state read as ``prepare`` reads it."""
        import mujoco


        r = self.run
        scene, w = r.scene, r.w
        qp = scene.qpos_adr[:, None] + np.arange(7)
        qv = scene.qvel_adr[:, None] + np.arange(6)
        d = scene.data
        d.qpos[qp[:, :3]] = np.asarray(over["agents.init_pos"], float)
        d.qpos[qp[:, 3:]] = euler_to_quat(np.asarray(over["agents.init_euler"], float))
        d.qvel[qv[:, :3]] = np.asarray(over["agents.init_vel"], float)
        mujoco.mj_forward(scene.model, d)
        read_state(0, w)
        for alias in {f for st in r.plan.pipeline for f in st.writes}:  # as prepare: observed = exact at t = 0
            getattr(w, alias)[...] = getattr(w, alias.split("_", 1)[1])

    def _refill(self, k0: int) -> None:
        r = self.run
        k1 = min(self.sc.steps, k0 + prepared.CHUNK)
        r.w = r.w.with_chunk(prepared.chunk_inputs(r, k0, k1))
        self.chunk_end = k1
        self.args = prepared.loop_args(r, self.m_ptr, self.d_ptr)

    def _span(self, k0: int, k1: int, head: bool, tail: bool) -> int:
        k, code = self.span(k0, k1, head, tail, *self.args)
        self.k_stop = k
        return int(code)

    def _observe(self, k: int) -> tuple[np.ndarray, dict]:
        w = self.run.w
        j = k // self.K if k % self.K == 0 else int(np.searchsorted(self.bounds_k, k))
        j = min(j, self.bounds_k.size - 1)
        return self.observer(w.obs_pos, w.obs_vel, w.obs_quat, w.obs_euler, w.obs_omega, w.leader_pos[k],
                             w.leader_vel[k], w.leader_acc[k], self.lo[j], self.hi[j])

    def controller_observation(self):
        """The protocol's Observation of the current step: what a controller used as a policy is given."""
        return binding_view.observation(self.run.w, self.k)

    def airframe(self):
        """The protocol's Airframe of this episode (masses, inertia, limits): what a controller used as a
        policy is reset with."""
        return binding_view.airframe(self.run.w, self.sc)

    # ------------------------------------------------------------------------------------------

    def step(self, action) -> StepOutcome:
        """One decision: clip and map the action onto the airframe's commands, simulate one control period,
        then observe, reward and check for termination (divergence, constraint, collision) or truncation
        at ``duration``."""
        if self.done:
            raise RuntimeError("step() after the episode ended: call reset()")
        a = check_action(action, self.n)
        clipped = np.clip(a, self.low_action, self.high_action)
        outside = int((clipped != a).any(axis=1).sum())
        self.clipped_actions += outside
        x = self.actions.physical(clipped)
        if self.action_type in ("attitude", "velocity"):
            self.ctrl.setpoint[...] = x
        elif self.commands == "rotors":
            self.ctrl.command[...] = x
        else:
            self.ctrl.command[...] = x[:, 0]
            self.ctrl.torque_command[...] = x[:, 1:]
        k0, steps = self.k, self.sc.steps
        k1 = min(steps, k0 + self.K)
        code, k = 0, k0
        while k < k1 and code == 0:
            if k == self.chunk_end:
                self._refill(k)
            kb = min(k1, self.chunk_end)
            code = self._span(k, kb, False, kb < steps)
            k = kb
        k_end = self.k_stop if code else k1
        if code == 0 and k1 == steps:  # the state after the last step (no step k1 to sense it for)

            read_state(k1, self.run.w)
        self.k = k_end
        obs, parts = self._observe(min(k_end, steps))
        reason = ""
        if code:
            reason = "diverged"
        elif self.config.terminate_on_violation and (parts["margins"] < 0).any():
            reason = "constraint"
        elif self._min_distance() < self.collision_distance:
            reason = "collision"
        terminated = bool(reason)
        truncated = not terminated and k1 >= steps
        normalised = clipped if self.actions.units == "normalised" else (clipped - self.actions.mid) / self.actions.half
        rewards = reward(parts["pos_err"], parts["vel_err"], parts["margins"], normalised, terminated,
                         self.config.reward)
        info = self._info(k_end, parts, code, reason)
        info["clipped_actions"] = outside
        self.done = terminated or truncated
        return StepOutcome(obs, rewards, terminated, truncated, info)

    def _min_distance(self) -> float:
        p = self.run.w.pos
        d = p[:, None, :] - p[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", d, d))
        dist[np.diag_indices(self.n)] = np.inf
        return float(dist.min()) if self.n > 1 else float("inf")

    def info_schema(self) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
        """Every numeric entry an ``info`` of this episode can hold, with its shape and dtype.

        The strings ``termination`` (always) and ``message`` (when an episode ends) are the only
        other entries; ``FormationVectorEnv`` lays its shared rows out from this.
        """
        w, n = self.run.w, self.n
        schema = {"t": ((), np.dtype(float)), "step": ((), np.dtype(int)), "pos_err": ((n, 3), np.dtype(float)),
                  "margins": ((n, 4), np.dtype(float))}
        for name in LOGGED_INFO:
            log = getattr(w, f"log_{name}")
            schema[name] = (log.shape[1:], log.dtype)
        schema["saturated"] = (w.log_clipped.shape[1:], w.log_clipped.dtype)
        schema["clipped_actions"] = ((), np.dtype(int))
        return schema

    def _info(self, k: int, parts: dict, code: int, reason: str) -> dict:
        """The per-step quantities the runner logs (its last logged row of this decision) and why an episode ended."""
        w, sc = self.run.w, self.sc
        info = {"t": k * sc.physics.timestep, "step": k, "pos_err": parts["pos_err"].copy(),
                "margins": parts["margins"].copy(), "termination": reason}
        if k > 0:  # the log's last row of this decision (at reset nothing is logged yet)
            row = min(k - 1, sc.steps - 1) // sc.output.log_every
            info.update({name: getattr(w, f"log_{name}")[row].copy() for name in LOGGED_INFO})
            info["saturated"] = w.log_clipped[row].copy()
        if code:
            agent, what = (int(x) for x in w.stop)
            info["message"] = envelope.divergence_message(k, code, agent, what, sc.physics.timestep, "policy")
        elif reason == "constraint":
            i, g = np.argwhere(parts["margins"] < 0)[0]
            info["message"] = f"constraint violated at t = {k * sc.physics.timestep:.3f} s: agent {i} group " \
                              f"{('p1', 'p2', 'att1', 'att2')[g]}"
        elif reason == "collision":
            info["message"] = f"two agents closer than {self.collision_distance:g} m at t = {k * sc.physics.timestep:.3f} s"
        return info
