"""The N-agent MuJoCo scene: arena + N copies of the quadrotor part (controllers/README.md §2).

The scene is composed with ``dm_control.mjcf`` and compiled once; everything the per-step path needs
(qpos/qvel addresses, the body that carries each quad's inertial, the actuator addresses, the limits)
is gathered here into index arrays, so that reading state and writing commands for all agents is a few
array operations (see :mod:`quavmj.physics.state`, :mod:`quavmj.physics.actuation`) with no Python loop over agents.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import warnings
from dataclasses import dataclass, field
from importlib.resources import files
from typing import Callable

# MUJOCO_GL is set to "egl" by quavmj/__init__.py before mujoco or dm_control are imported: with
# GLFW and no display they warn (an error under the test suite's filterwarnings = error).
import mujoco
import numpy as np
from dm_control import mjcf
from numpy.typing import ArrayLike, NDArray

from quavmj.physics import wrench_callback as stage_forces
from quavmj.physics.scene_config import AIR_DENSITY, AIR_VISCOSITY, SceneConfig

__all__ = [
    "Scene",
    "build_scene",
    "euler_to_quat",
]


def euler_to_quat(euler: ArrayLike) -> NDArray[np.float64]:
    """ZYX Euler ``(..., 3)`` -> quaternion ``(..., 4)`` (w, x, y, z) of ``R = Rz(psi) Ry(theta) Rx(phi)``."""
    e = np.asarray(euler, dtype=float) * 0.5
    cr, sr = np.cos(e[..., 0]), np.sin(e[..., 0])
    cp, sp = np.cos(e[..., 1]), np.sin(e[..., 1])
    cy, sy = np.cos(e[..., 2]), np.sin(e[..., 2])
    return np.stack(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ],
        axis=-1,
    )


@dataclass(eq=False)
class Scene:
    """A compiled scene and the index arrays of its agents.

    ``model``/``data`` are raw ``mujoco.MjModel``/``MjData`` (not dm_control's Physics wrappers: the
    per-step path indexes their arrays directly). ``qpos_adr[i]`` is the first of agent i's 7 free-joint
    qpos entries (position, quaternion w,x,y,z), ``qvel_adr[i]`` the first of its 6 qvel entries (world
    linear velocity, body angular velocity), ``body_id[i]`` the body ``quad_i/`` (the attachment frame,
    one body per quad: see ``_flatten_core``) that carries the inertial (xfrc_applied there acts at
    the COM), ``ctrl_adr[i]`` the thrust actuator (tau_x, tau_y, tau_z follow; -1 in wrench mode,
    which has no actuators). ``model`` is the scene's own; ``mjcf_model`` is the composed tree it was
    compiled from, or ``None`` when the model was copied from one built before in this process.
    """

    config: SceneConfig
    mjcf_model: mjcf.RootElement | None
    model: mujoco.MjModel
    data: mujoco.MjData
    n: int
    mass: NDArray[np.float64]
    inertia: NDArray[np.float64]
    body_id: NDArray[np.int64]
    qpos_adr: NDArray[np.int64]
    qvel_adr: NDArray[np.int64]
    ctrl_adr: NDArray[np.int64]
    thrust_max: NDArray[np.float64]
    torque_max: NDArray[np.float64]
    h: float
    qpos0: NDArray[np.float64] = field(repr=False)
    qvel0: NDArray[np.float64] = field(repr=False)
    contact_sensor_adr: NDArray[np.int64] | None = None  # (N,) sensordata index of each quad's contact sensor

    @property
    def wrench_mode(self) -> bool:
        """Whether commands reach MuJoCo as generalized forces at every integrator stage (``actuation =
        "wrench"``, no actuators in the model); False when the wrench path failed its self-test and the
        MJCF actuators are used."""
        return self.config.actuation == "wrench"

    def reset(self) -> None:
        """Back to the configured initial state (mj_resetData clears ctrl and xfrc_applied too)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.qpos0
        self.data.qvel[:] = self.qvel0
        mujoco.mj_forward(self.model, self.data)


def _load_part(name: str) -> mjcf.RootElement:
    return mjcf.from_xml_string((files("quavmj.assets") / name).read_text())


def _flatten_core(quad: mjcf.RootElement) -> NDArray[np.float64]:
    """Move the children of body ``core`` into the part's worldbody and remove the body.

    Why: attached as it is, every quad would be two MuJoCo bodies, the attachment frame carrying
    the free joint and ``core`` welded to it; MuJoCo's per-body passes (kinematics, composite
    inertia, RNE) would then visit twice the bodies for nothing: 9.3 instead of 10.3 µs per RK4 step
    at N = 4 and 93 instead of 103 µs at N = 64 (wrench mode, best of 5). The asset keeps ``core``
    so that it loads and reads as one quadrotor on its own; the caller puts ``core``'s
    ``<inertial>`` on the attachment frame (a worldbody has none). ``compiler fusestatic`` would do
    the same but re-diagonalises the fused inertia into a permuted, rotated frame. Returns the
    position of ``core``'s inertial (the COM).
    """
    core = quad.find("body", "core")
    com = np.array(core.inertial.pos, dtype=float)
    moved = []
    for child in core.all_children():
        if child.tag in ("geom", "site"):
            moved.append((child.tag, child.get_attributes()))
        elif child.tag != "inertial":
            raise RuntimeError(f"quadrotor.xml: body core holds a <{child.tag}> that the scene cannot flatten")
    users = [(el, attr, ref.tag, ref.name) for kind in ("actuator", "sensor") for el in quad.find_all(kind)
             for attr in ("site", "objname") if isinstance(ref := getattr(el, attr, None), mjcf.Element)]
    core.remove()  # first: the moved elements keep their names
    for tag, attributes in moved:
        quad.worldbody.add(tag, **attributes)
    for el, attr, tag, name in users:  # the references pointed at the removed elements
        setattr(el, attr, quad.find(tag, name))
    return com


#: Compiled models of this process, by configuration (:func:`_compiled`); the oldest goes first.
#: Only the models: a composed tree is ~100x a model's memory (it is the Scene's until the run ends).
_COMPILED: dict[bytes, mujoco.MjModel] = {}
_COMPILED_MAX = 8


def _config_key(config: SceneConfig) -> bytes:
    """Every field of ``config`` as bytes (arrays with their shape and dtype), and the two MJCF files:
    equal keys compose equal models."""
    parts = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if isinstance(value, np.ndarray):
            parts.append(f"{f.name}={value.dtype.str}{value.shape}:".encode() + value.tobytes())
        else:
            parts.append(f"{f.name}={value!r}".encode())
    for name in ("arena.xml", "quadrotor.xml"):
        parts.append((files("quavmj.assets") / name).read_bytes())
    return hashlib.sha256(b"\0".join(parts)).digest()


def _compiled(config: SceneConfig, progress: Callable[[int, int], None] | None) -> tuple[mjcf.RootElement | None, mujoco.MjModel]:
    """The composed MJCF tree (``None`` from the cache) and compiled model of ``config``, composed
    once per process.

    Why: composing with ``dm_control.mjcf`` costs ~40 ms per agent (2.6 s at N = 64), and a
    benchmark, a sweep's worker or a test file builds the same scene again and again. MuJoCo
    compiles the same XML to the same model, so a copy of the cached one is the model a new
    composition would give (``tests/physics/test_scene.py`` checks it field by field). The cached model
    is never handed out to be edited: :func:`build_scene` copies it.
    """
    key = _config_key(config)
    hit = _COMPILED.get(key)
    if hit is not None:  # nothing to wait for: no progress to report
        return None, hit
    arena = _compose(config, progress)
    model = mjcf.Physics.from_mjcf_model(arena).model.ptr
    while len(_COMPILED) >= _COMPILED_MAX:
        del _COMPILED[next(iter(_COMPILED))]
    _COMPILED[key] = model
    return arena, model


def _compose(config: SceneConfig, progress: Callable[[int, int], None] | None) -> mjcf.RootElement:
    """The arena with N quadrotors attached, as ``dm_control.mjcf`` elements (not compiled)."""
    n = config.n_agents
    arena = _load_part("arena.xml")
    arena.model = "formation"
    arena.option.timestep = config.timestep
    arena.option.integrator = config.integrator
    arena.option.gravity = [0.0, 0.0, -config.gravity]
    if config.fluid:
        arena.option.density = AIR_DENSITY
        arena.option.viscosity = AIR_VISCOSITY

    quad_xml = (files("quavmj.assets") / "quadrotor.xml").read_text()
    wrench = config.actuation == "wrench"  # decided by build_scene (the wrench path's self-test)
    for i in range(n):
        quad = mjcf.from_xml_string(quad_xml)  # a fresh element tree per copy (dm_control rule)
        quad.model = f"quad_{i}"
        com = _flatten_core(quad)
        if wrench:
            for act in quad.find_all("actuator"):
                act.remove()
        else:
            quad.find("actuator", "thrust").ctrlrange = [0.0, config.thrust_max[i]]
            for k, axis in enumerate("xyz"):
                tmax = config.torque_max[i, k]
                quad.find("actuator", f"tau_{axis}").ctrlrange = [-tmax, tmax]
        if not config.sensors:
            for sensor in quad.find_all("sensor"):
                sensor.remove()
        if not config.visuals:
            for geom in quad.find_all("geom"):
                geom.remove()
        if config.collision is not None:
            radius, half = config.collision
            quad.worldbody.add("geom", name="collision", type="ellipsoid", size=[radius, radius, half], pos=com,
                               contype=1, conaffinity=1, mass=0, group=3, rgba=[1, 0.4, 0.1, 0.2])
        frame = arena.attach(quad)
        frame.pos = config.init_pos[i]
        frame.add("freejoint")
        frame.add("inertial", pos=com, mass=config.mass[i], diaginertia=config.inertia[i])
        if progress is not None:
            progress(i + 1, n)

    if config.collision is not None:
        arena.option.flag.contact = "enable"
        for i in range(n):
            arena.sensor.add("contact", name=f"contact_{i}", subtree1=f"quad_{i}/", data="found", reduce="mindist",
                             num=1)
    if wrench:  # room for the stage-force callback's commands (quavmj.physics.wrench_callback)
        arena.size.nuserdata = stage_forces.userdata_size(n)
    return arena


def build_scene(config: SceneConfig | None = None, progress: Callable[[int, int], None] | None = None) -> Scene:
    """Compose the arena and N quadrotors ``quad_0 .. quad_{N-1}``, compile once, index the agents.

    ``progress(i, n)`` after each agent is composed (a large N takes minutes: ~40 ms per agent);
    ``progress(n, n)``, the last, comes just before MuJoCo compiles the model. A configuration
    built before in this process is not composed again: its compiled model is copied
    (:func:`_compiled`), with no ``progress`` call.
    """
    config = SceneConfig() if config is None else config
    n = config.n_agents
    wrench = config.actuation == "wrench"
    if wrench:
        ok, why = stage_forces.self_test()
        if not ok:  # the probed mjData layout is not trusted: the exact, slower actuator path
            warnings.warn(f"physics.actuation: the wrench path failed its self-test on this MuJoCo build "
                          f"({why}); using the MJCF actuators instead", RuntimeWarning, stacklevel=2)
            config = dataclasses.replace(config, actuation="actuators")
            wrench = False
        stage_forces.install()  # commands reach MuJoCo through the stage-force callback (physics.wrench_callback)
    arena, compiled = _compiled(config, progress)
    model = copy.copy(compiled)  # a model of the caller's own: editing it leaves the cached one as built
    # Own the MjData: the Physics wrapper is dropped, the model is kept alive by our reference.
    data = mujoco.MjData(model)

    def ids(kind, fmt: str) -> NDArray[np.int64]:
        return np.array([mujoco.mj_name2id(model, kind, fmt.format(i)) for i in range(n)], dtype=np.int64)

    body_id = ids(mujoco.mjtObj.mjOBJ_BODY, "quad_{}/")
    joint_id = ids(mujoco.mjtObj.mjOBJ_JOINT, "quad_{}/")
    if (body_id < 0).any() or (joint_id < 0).any():
        raise RuntimeError("scene compiled without the expected quad_i/ bodies or free joints")
    qpos_adr = model.jnt_qposadr[joint_id].astype(np.int64)
    qvel_adr = model.jnt_dofadr[joint_id].astype(np.int64)
    if wrench:
        ctrl_adr = np.full(n, -1, dtype=np.int64)
    else:
        ctrl_adr = ids(mujoco.mjtObj.mjOBJ_ACTUATOR, "quad_{}/thrust")
        for k, axis in enumerate("xyz"):
            if not np.array_equal(ids(mujoco.mjtObj.mjOBJ_ACTUATOR, f"quad_{{}}/tau_{axis}"), ctrl_adr + k + 1):
                raise RuntimeError("actuators of a quad are not contiguous thrust, tau_x, tau_y, tau_z")

    qpos0 = model.qpos0.copy()
    qvel0 = np.zeros(model.nv)
    idx = qpos_adr[:, None] + np.arange(7)
    qpos0[idx[:, :3]] = config.init_pos
    qpos0[idx[:, 3:]] = euler_to_quat(config.init_euler)
    idv = qvel_adr[:, None] + np.arange(6)
    qvel0[idv[:, :3]] = config.init_vel
    qvel0[idv[:, 3:]] = config.init_omega

    scene = Scene(
        config=config,
        mjcf_model=arena,
        model=model,
        data=data,
        n=n,
        mass=np.asarray(model.body_mass[body_id], dtype=float).copy(),
        inertia=np.asarray(model.body_inertia[body_id], dtype=float).copy(),
        body_id=body_id,
        qpos_adr=qpos_adr,
        qvel_adr=qvel_adr,
        ctrl_adr=ctrl_adr,
        thrust_max=np.array(config.thrust_max, dtype=float),
        torque_max=np.array(config.torque_max, dtype=float),
        h=float(model.opt.timestep),
        qpos0=qpos0,
        qvel0=qvel0,
        contact_sensor_adr=None if config.collision is None else np.array(
            [model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"contact_{i}")] for i in range(n)],
            dtype=np.int64),
    )
    scene.reset()
    return scene
