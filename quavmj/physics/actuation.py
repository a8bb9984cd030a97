"""Everything that acts on the bodies in one step: commands and disturbances.

One compiled kernel writes, for all agents,

* the commands: thrust ``F`` along body +z and body torque ``tau`` -- into ``data.ctrl`` (the MJCF
  site motors, "actuators" mode) or into ``data.userdata``, from which ``quavmj.physics.wrench_callback``
  re-applies them as generalized forces at every integrator stage ("wrench" mode, no actuators in
  the model);
* the disturbance wrench of controllers/README.md §2: force ``m D1`` and world torque
  ``R (J D2)`` at the COM (``R`` at the start of the step, held in the world frame over it), through
  ``data.xfrc_applied`` in both modes.

Commands outside ``[0, thrust_max]`` / ``[-torque_max, torque_max]`` are clipped to the limit (what
MuJoCo's ``ctrlrange`` would do silently) and the agent is flagged, so saturation is reported.
``xfrc_applied`` persists across steps in MuJoCo; the kernel overwrites the agents' rows every step.
The two modes give the same trajectory to rounding under every integrator (tests/physics/test_physics_vs_model.py).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from quavmj.physics.wrench_callback import HEADER as SF_HEADER
from quavmj.physics.wrench_callback import MAGIC as SF_MAGIC
from quavmj.physics.wrench_callback import ROW as SF_ROW

__all__ = ["apply", "apply_kernel"]


@numba.njit(cache=True)
def apply_kernel(
    ctrl,
    xfrc,
    userdata,
    body_id,
    dof_adr,
    ctrl_adr,
    R,
    mass,
    inertia,
    thrust_cmd,
    torque_cmd,
    thrust_max,
    torque_max,
    D1,
    D2,
    wrench_mode,
    clipped,
) -> int:
    """Write commands and disturbances of N agents; return how many agents had a command clipped.

    Args (agent axis first): ``ctrl`` = ``data.ctrl``, ``xfrc`` = ``data.xfrc_applied`` ``(nbody,6)``,
    ``userdata`` = ``data.userdata`` (wrench mode: ``stage_forces.userdata_size(N)`` long),
    ``body_id (N,)``, ``dof_adr (N,)`` (first free-joint dof), ``ctrl_adr (N,)`` (thrust; tau_x..z
    follow), ``R (N,3,3)`` at the start of the step, ``mass (N,)``, ``inertia (N,3)``,
    ``thrust_cmd (N,)`` [N], ``torque_cmd (N,3)`` [N m], ``thrust_max (N,)``, ``torque_max (N,3)``,
    ``D1 (N,3)`` [m/s^2, world], ``D2 (N,3)`` [rad/s^2, body], ``wrench_mode`` (bool), ``clipped (N,)``
    bool, written. The inputs are not modified: the applied command is ``clip(cmd)``, and
    ``clipped[i]`` says whether it differs from ``cmd``.
    """
    n_clipped = 0
    n = body_id.shape[0]
    nv = 0
    for i in range(n):
        F = thrust_cmd[i]
        flag = False
        if not F >= 0.0:  # also catches NaN: it is clipped to 0 and flagged, never passed on
            F = 0.0
            flag = True
        elif F > thrust_max[i]:
            F = thrust_max[i]
            flag = True
        tx, ty, tz = torque_cmd[i, 0], torque_cmd[i, 1], torque_cmd[i, 2]
        lx, ly, lz = torque_max[i, 0], torque_max[i, 1], torque_max[i, 2]
        if not abs(tx) <= lx:
            tx = lx if tx > 0.0 else (-lx if tx < 0.0 else 0.0)
            flag = True
        if not abs(ty) <= ly:
            ty = ly if ty > 0.0 else (-ly if ty < 0.0 else 0.0)
            flag = True
        if not abs(tz) <= lz:
            tz = lz if tz > 0.0 else (-lz if tz < 0.0 else 0.0)
            flag = True
        clipped[i] = flag
        if flag:
            n_clipped += 1

        m = mass[i]
        # Disturbance wrench (controllers/README.md §2): force m D1, body torque J D2 rotated to world.
        fx, fy, fz = m * D1[i, 0], m * D1[i, 1], m * D1[i, 2]
        bx, by, bz = inertia[i, 0] * D2[i, 0], inertia[i, 1] * D2[i, 1], inertia[i, 2] * D2[i, 2]
        twx = R[i, 0, 0] * bx + R[i, 0, 1] * by + R[i, 0, 2] * bz
        twy = R[i, 1, 0] * bx + R[i, 1, 1] * by + R[i, 1, 2] * bz
        twz = R[i, 2, 0] * bx + R[i, 2, 1] * by + R[i, 2, 2] * bz
        b = body_id[i]
        xfrc[b, 0] = fx
        xfrc[b, 1] = fy
        xfrc[b, 2] = fz
        xfrc[b, 3] = twx
        xfrc[b, 4] = twy
        xfrc[b, 5] = twz
        if wrench_mode:  # the row quavmj.physics.wrench_callback reads at every stage
            r = SF_HEADER + SF_ROW * i
            userdata[r] = b
            userdata[r + 1] = dof_adr[i]
            userdata[r + 2] = F
            userdata[r + 3] = tx
            userdata[r + 4] = ty
            userdata[r + 5] = tz
            nv = max(nv, dof_adr[i] + 6)
        else:
            c = ctrl_adr[i]
            ctrl[c] = F
            ctrl[c + 1] = tx
            ctrl[c + 2] = ty
            ctrl[c + 3] = tz
    if wrench_mode:
        # The whole table, header included, every step: mj_resetData zeroes userdata, and a table
        # rewritten here can never be stale. The magic goes last: the callback acts only on a
        # complete table.
        userdata[1] = n
        userdata[2] = xfrc.shape[0]  # nbody
        userdata[3] = nv
        userdata[0] = SF_MAGIC
    return n_clipped


def _check(name: str, arr, shape: tuple[int, ...]) -> NDArray[np.float64]:
    a = np.asarray(arr, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    return a


def apply(
    scene,
    state,
    thrust,
    torque,
    D1,
    D2,
    clipped: NDArray[np.bool_] | None = None,
) -> int:
    """Checked convenience wrapper of :func:`apply_kernel` for ``scene`` at attitude ``state.R``.

    ``thrust (N,)``, ``torque (N,3)``, ``D1``/``D2 (N,3)``; ``clipped (N,)`` bool is filled if given.
    Returns the number of agents whose command was clipped.
    """
    n = scene.n
    thrust = _check("thrust", thrust, (n,))
    torque = _check("torque", torque, (n, 3))
    D1 = _check("D1", D1, (n, 3))
    D2 = _check("D2", D2, (n, 3))
    if state.R.shape != (n, 3, 3):
        raise ValueError(f"state.R: expected shape {(n, 3, 3)}, got {state.R.shape}")
    if clipped is None:
        clipped = np.zeros(n, dtype=np.bool_)
    elif clipped.shape != (n,) or clipped.dtype != np.bool_:
        raise ValueError(f"clipped: expected a bool array of shape {(n,)}, got {clipped.dtype} {clipped.shape}")
    for name, arr in (("D1", D1), ("D2", D2)):
        if not np.isfinite(arr).all():
            i = int(np.argwhere(~np.isfinite(arr))[0, 0])
            raise ValueError(f"{name}[{i}]: disturbance must be finite, got {arr[i].tolist()}")
    data = scene.data
    return apply_kernel(
        data.ctrl, data.xfrc_applied, data.userdata, scene.body_id, scene.qvel_adr, scene.ctrl_adr, state.R,
        scene.mass, scene.inertia, thrust, torque, scene.thrust_max, scene.torque_max, D1, D2,
        scene.wrench_mode, clipped,
    )
