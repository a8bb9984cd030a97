"""The MuJoCo scene a scenario asks for (:class:`quavmj.physics.scene_config.SceneConfig`): the runner builds it, the video
renders it with visuals on."""

from __future__ import annotations

import numpy as np

from quavmj.config.scenario import Scenario
from quavmj.physics.scene_config import SceneConfig
from quavmj.simulation.stages.switches import collisions_on


def scene_config(sc: Scenario) -> SceneConfig:
    """The scene of ``sc``: its agents' initial states, masses, inertias and limits, the actuation and the
    collision geometry (``None`` when the run has no collisions)."""
    n = sc.n
    ag, af = sc.agents, sc.airframe
    actuation = sc.actuation
    offsets = np.asarray(ag.offsets, dtype=float)
    thrust_max, torque_max = af.limits()
    return SceneConfig(
        n_agents=n,
        init_pos=offsets if ag.init_pos is None else np.broadcast_to(np.asarray(ag.init_pos, float), (n, 3)),
        init_euler=None if ag.init_euler is None else np.broadcast_to(np.asarray(ag.init_euler, float), (n, 3)),
        init_vel=None if ag.init_vel is None else np.broadcast_to(np.asarray(ag.init_vel, float), (n, 3)),
        init_omega=None if ag.init_omega is None else np.broadcast_to(np.asarray(ag.init_omega, float), (n, 3)),
        mass=np.full(n, af.mass) if ag.mass is None else np.broadcast_to(np.asarray(ag.mass, float), (n,)),
        inertia=np.broadcast_to(np.asarray(af.inertia if ag.inertia is None else ag.inertia, float), (n, 3)),
        thrust_max=np.full(n, thrust_max),
        torque_max=np.broadcast_to(np.asarray(torque_max, float), (n, 3)),
        integrator=sc.physics.integrator,
        timestep=sc.physics.timestep,
        gravity=sc.physics.gravity,
        fluid=sc.physics.fluid,
        actuation=actuation,
        visuals=sc.physics.visual_geoms,
        collision=_collision(sc),
    )


def _collision(sc: Scenario) -> tuple[float, float] | None:
    if not collisions_on(sc):
        return None
    r = sc.airframe.rotors()  # the preset's collision size (an ideal airframe's preset is "paper")
    return r.collision_radius, r.collision_half_height


