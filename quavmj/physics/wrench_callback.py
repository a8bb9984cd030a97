"""The wrench actuation path: body-frame commands re-applied at every integrator stage.

Why a callback. In wrench mode (no actuators in the model: site transmissions make ``mj_step``
grow as N^2) the commands must reach MuJoCo as applied forces. ``xfrc_applied`` and
``qfrc_applied`` are held fixed over the four RK4 stages, while a thrust along body z turns with
the body inside the step, as the site motors and eq. (1) have it: written once per step, the two
paths differ by O(h) (2e-3 m over 1 s). MuJoCo calls ``mjcb_control`` at the start of the
actuation stage of *every* forward pass, including each RK4 stage, so a callback that recomputes
the force from that stage's attitude reproduces the actuator path to rounding.

What it writes. For every quavmj agent of the ``MjData`` being stepped, into the 6 ``qfrc_applied``
entries of its free joint (linear part: world force at the body origin, which is the COM;
angular part: torque in the body frame)::

    f   = F R e3        (world)
    tau = tau_cmd       (body)

with ``R`` the stage's attitude (``xmat``) and the command ``(F, tau_cmd)`` written once per step by
``quavmj.physics.actuation`` into ``userdata``. The disturbance wrench stays in ``xfrc_applied`` (held in
the world frame over the step, as controllers/README.md §2 has it), in both actuation modes.

``userdata`` layout (``HEADER + ROW * n`` doubles, sized by ``quavmj.physics.scene``)::

    [MAGIC, n, nbody, nv,  then per agent: body, dof, F, tx, ty, tz]

The callback is process-wide (a C global of libmujoco); it does nothing for an ``MjData`` whose
``userdata`` does not start with ``MAGIC``, so other models in the process are untouched.
It cannot share the slot with another ``mjcb_control``: :func:`install` refuses to replace one.
"""

from __future__ import annotations

import ctypes
import functools
import threading

import mujoco
import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

__all__ = ["HEADER", "ROW", "MAGIC", "userdata_size", "install", "installed", "field_offsets", "self_test"]

HEADER, ROW = 4, 6
#: Marks an MjData prepared by quavmj (any value an unrelated model is unlikely to hold).
MAGIC = 7.1517596e9


def userdata_size(n: int) -> int:
    """``nuserdata`` a wrench-mode scene of ``n`` agents needs."""
    return HEADER + ROW * n


@functools.cache
def field_offsets() -> tuple[int, int, int]:
    """Word offsets of the ``xmat``, ``qfrc_applied`` and ``userdata`` pointers in ``mjData``.

    Found at run time, from the libmujoco in use: the pointer fields of a probe ``MjData`` are
    matched against the addresses of the bindings' arrays. (The wheel ships ``mjdata.h`` but no
    machine-readable layout of the struct; a probe reads the build actually loaded.) The result is
    only trusted after :func:`self_test` has flown the callback against the MJCF actuators. Arrays of size 0 share the address of
    the next field, so the probe gives every field involved (and the one before it) a size, and
    the last match is the field itself (MuJoCo lays the fields out in declaration order).
    """
    probe = mujoco.MjModel.from_xml_string(
        '<mujoco><size nuserdata="1"/><worldbody><body><freejoint/><geom size=".1"/><site name="s"/>'
        '</body></worldbody><actuator><motor site="s"/></actuator></mujoco>'
    )
    data = mujoco.MjData(probe)
    targets = [getattr(data, name).ctypes.data for name in ("xmat", "qfrc_applied", "userdata")]
    # Read the struct page by page and stop once every field is found: a page holding part of the
    # struct is mapped, reading past its end might not be.
    start, page = data._address, 4096
    end = (start // page + 1) * page
    while end - start < 1 << 22:
        words = np.frombuffer(ctypes.string_at(start, (end - start) // 8 * 8), dtype=np.int64)
        hits = [np.flatnonzero(words == t) for t in targets]
        if all(h.size for h in hits) and words[-1] not in targets:
            return tuple(int(h[-1]) for h in hits)
        end += page
    raise RuntimeError("mjData.xmat/qfrc_applied/userdata not found in the struct of this MuJoCo build")


# Set by _callback() before it compiles _stage_forces (numba freezes globals at compile time).
_OFF_XMAT = _OFF_QFRC = _OFF_USER = _WORDS = -1


@intrinsic
def _as_ptr(typingctx, address):
    """int64 address -> void*."""

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.voidptr))

    return types.voidptr(types.int64), codegen


@intrinsic
def _as_int(typingctx, pointer):
    """void* -> int64 address."""

    def codegen(context, builder, signature, args):
        return builder.ptrtoint(args[0], context.get_value_type(types.int64))

    return types.int64(types.voidptr), codegen


def _stage_forces(m, d):
    """``mjcb_control``: write the agents' ``qfrc_applied`` from ``userdata`` (module docstring).

    Called with ``m == NULL`` (never by MuJoCo), it writes the three field offsets it was compiled
    with into the int64[3] at ``d`` instead: :func:`install` checks them against this build.
    """
    if _as_int(m) == 0:
        out = numba.carray(d, (3,), np.int64)
        out[0], out[1], out[2] = _OFF_XMAT, _OFF_QFRC, _OFF_USER
        return
    words = numba.carray(d, (_WORDS,), np.int64)
    user = words[_OFF_USER]
    if user == 0:
        return
    head = numba.carray(_as_ptr(user), (HEADER,), np.float64)
    if head[0] != MAGIC:
        return
    n, nbody, nv = int(head[1]), int(head[2]), int(head[3])
    u = numba.carray(_as_ptr(user), (HEADER + ROW * n,), np.float64)
    xmat = numba.carray(_as_ptr(words[_OFF_XMAT]), (9 * nbody,), np.float64)
    qfrc = numba.carray(_as_ptr(words[_OFF_QFRC]), (nv,), np.float64)
    for i in range(n):
        r = HEADER + ROW * i
        b, v = 9 * int(u[r]), int(u[r + 1])
        F = u[r + 2]
        # xmat is row-major: R[j, k] = xmat[b + 3 j + k]; R e3 is the third column.
        qfrc[v] = F * xmat[b + 2]
        qfrc[v + 1] = F * xmat[b + 5]
        qfrc[v + 2] = F * xmat[b + 8]
        qfrc[v + 3] = u[r + 3]
        qfrc[v + 4] = u[r + 4]
        qfrc[v + 5] = u[r + 5]


_lock = threading.Lock()


@functools.cache
def _callback():
    """The compiled callback (loaded from numba's cache after the first run: ~0.5 s to compile).

    Compiled on first use, not at import: only wrench-mode scenes need it."""
    global _OFF_XMAT, _OFF_QFRC, _OFF_USER, _WORDS
    _OFF_XMAT, _OFF_QFRC, _OFF_USER = field_offsets()
    _WORDS = max(_OFF_XMAT, _OFF_QFRC, _OFF_USER) + 1
    return numba.cfunc(types.void(types.voidptr, types.voidptr), cache=True)(_stage_forces)


_installed = None  # the ctypes object handed to MuJoCo


def installed() -> bool:
    """Whether MuJoCo's ``mjcb_control`` is this module's callback."""
    return _installed is not None and mujoco.get_mjcb_control() is _installed


def install() -> None:
    """Make :func:`_stage_forces` MuJoCo's ``mjcb_control`` (idempotent, thread-safe).

    Raises RuntimeError if another ``mjcb_control`` is set (quavmj would silently disable it). A
    cached compilation made for a MuJoCo build with another ``mjData`` layout is detected and
    recompiled.
    """
    global _installed
    with _lock:
        if installed():
            return
        current = mujoco.get_mjcb_control()
        if current is not None:
            raise RuntimeError(
                f"wrench actuation needs MuJoCo's mjcb_control, which is set to {current!r}; "
                "unset it (mujoco.set_mjcb_control(None)) or use physics.actuation = 'actuators'"
            )
        cb = _callback()
        compiled = np.zeros(3, dtype=np.int64)
        ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(cb.address)(None, compiled.ctypes.data)
        if tuple(compiled) != field_offsets():  # a cache from a MuJoCo build with another layout
            cb = numba.cfunc(types.void(types.voidptr, types.voidptr), cache=False)(_stage_forces)
        _installed = cb.ctypes
        mujoco.set_mjcb_control(_installed)


_PROBE = """<mujoco><option timestep="0.001" integrator="RK4"/><size nuserdata="{nuser}"/><worldbody>
<body name="q" pos="0 0 1"><freejoint/><inertial pos="0 0 0" mass="1.4" diaginertia="0.0211 0.0219 0.0366"/>
<site name="com"/></body></worldbody>{actuators}</mujoco>"""
_MOTORS = ('<actuator><motor site="com" gear="0 0 1 0 0 0"/><motor site="com" gear="0 0 0 1 0 0"/>'
           '<motor site="com" gear="0 0 0 0 1 0"/><motor site="com" gear="0 0 0 0 0 1"/></actuator>')


@functools.cache
def self_test(steps: int = 300, tol: float = 1e-9) -> tuple[bool, str]:
    """Fly one probe quad through the site motors and through this callback: ``(ok, why)``.

    The same thrust and torque commands (varying every step, with the body tilting and spinning)
    drive a model with the four MJCF motors of the quadrotor asset and a model without actuators
    whose ``userdata`` table the callback reads, under RK4. The two paths must agree to ``tol``
    (they agree to ~1e-15 where the field offsets are right; wrong offsets would apply the force
    to the wrong array or not at all). Run once per process, before the first wrench-mode scene.
    """
    try:
        install()
        act = mujoco.MjModel.from_xml_string(_PROBE.format(nuser=0, actuators=_MOTORS))
        wre = mujoco.MjModel.from_xml_string(_PROBE.format(nuser=userdata_size(1), actuators=""))
        da, dw = mujoco.MjData(act), mujoco.MjData(wre)
        for k in range(steps):
            cmd = np.array([16.0 + 4.0 * np.sin(k / 20), 0.02 * np.sin(k / 7), 0.03 * np.cos(k / 11), 0.01])
            da.ctrl[:] = cmd
            dw.userdata[HEADER:HEADER + ROW] = [1, 0, *cmd]  # body 1, dof 0, F, tau
            dw.userdata[1:HEADER] = [1, wre.nbody, wre.nv]
            dw.userdata[0] = MAGIC
            mujoco.mj_step(act, da)
            mujoco.mj_step(wre, dw)
        gap = float(max(np.abs(da.qpos - dw.qpos).max(), np.abs(da.qvel - dw.qvel).max()))
    except Exception as err:  # a build the probe does not understand
        return False, f"{type(err).__name__}: {err}"
    if not gap <= tol:
        return False, f"the callback's trajectory differs from the actuators' by {gap:.3g} after {steps} steps"
    return True, ""
