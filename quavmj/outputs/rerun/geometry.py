"""What a recording draws of one quadrotor: the MJCF geoms of its body, as rerun primitives."""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib.resources import files

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from quavmj.outputs.rerun.batch import components

__all__ = ["GeomShape", "QuadGeometry", "geometry_statics", "xyzw"]


def xyzw(q_wxyz: NDArray) -> NDArray[np.float32]:
    """MuJoCo (w,x,y,z) -> rerun (x,y,z,w): the one place the order changes (controllers/README.md §1)."""
    return np.ascontiguousarray(np.asarray(q_wxyz)[..., [1, 2, 3, 0]], dtype=np.float32)


@dataclass(frozen=True, eq=False)
class GeomShape:
    """One MuJoCo geom in the frame of body ``core``: MuJoCo's size convention (half extents)."""

    name: str
    kind: str  # "box" | "sphere" | "capsule" | "cylinder" | "ellipsoid" | "mesh"
    pos: NDArray[np.float64]  # (3,)
    quat: NDArray[np.float64]  # (4,) w,x,y,z
    size: NDArray[np.float64]  # (3,) mj geom_size
    rgba: tuple[int, int, int, int]
    vertices: NDArray[np.float32] | None = None  # mesh only, in the geom frame
    faces: NDArray[np.int32] | None = None


@dataclass(frozen=True, eq=False)
class QuadGeometry:
    """What the recording draws of one quadrotor, and the mass that scales its thrust arrow."""

    shapes: tuple[GeomShape, ...]
    mass: float
    gravity: float
    extent: float  # [m] radius of the airframe about its COM, for the camera

    @classmethod
    def from_mjcf(cls, path: str | os.PathLike | None = None, body: str = "core") -> QuadGeometry:
        """Read the geoms of ``body`` (and of its descendants) from an MJCF file.

        Defaults to the packaged ``quavmj.assets/quadrotor.xml``. The poses are taken after
        ``mj_kinematics`` at ``qpos0`` relative to ``body``, so geoms of child bodies (if any) and
        ``fromto`` capsules land where MuJoCo puts them.
        """
        import mujoco

        if path is None:
            path = files("quavmj.assets") / "quadrotor.xml"
        model = mujoco.MjModel.from_xml_path(str(path))
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid < 0:
            raise ValueError(f"geometry: no body {body!r} in {path}")
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        R0, p0 = data.xmat[bid].reshape(3, 3), data.xpos[bid]
        kinds = {
            mujoco.mjtGeom.mjGEOM_BOX: "box",
            mujoco.mjtGeom.mjGEOM_SPHERE: "sphere",
            mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule",
            mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinder",
            mujoco.mjtGeom.mjGEOM_ELLIPSOID: "ellipsoid",
            mujoco.mjtGeom.mjGEOM_MESH: "mesh",
        }
        shapes = []
        extent = 0.0
        for g in range(model.ngeom):
            b = int(model.geom_bodyid[g])
            while b not in (0, bid):
                b = int(model.body_parentid[b])
            kind = kinds.get(int(model.geom_type[g]))
            if b != bid or kind is None:
                continue
            R = R0.T @ data.geom_xmat[g].reshape(3, 3)
            pos = R0.T @ (data.geom_xpos[g] - p0)
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, R.reshape(-1))
            matid = int(model.geom_matid[g])
            rgba = model.mat_rgba[matid] if matid >= 0 else model.geom_rgba[g]
            verts = faces = None
            if kind == "mesh":
                m = int(model.geom_dataid[g])
                v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
                f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
                verts = model.mesh_vert[v0:v0 + nv].astype(np.float32)
                faces = model.mesh_face[f0:f0 + nf].astype(np.int32)
            name = model.geom(g).name or f"geom_{g}"
            shapes.append(GeomShape(name, kind, pos, quat, model.geom_size[g].copy(),
                                    tuple(int(round(255 * c)) for c in rgba), verts, faces))
            extent = max(extent, float(np.linalg.norm(pos)) + float(model.geom_rbound[g]))
        if not shapes:
            raise ValueError(f"geometry: body {body!r} in {path} has no drawable geom")
        return cls(tuple(shapes), float(model.body_subtreemass[bid]),
                   float(np.linalg.norm(model.opt.gravity)), extent)


def _archetypes(geometry: QuadGeometry) -> list[tuple[str, object]]:
    """Each geom as the closest rerun primitive, in the quad's body frame: ``(geom/<name>, archetype)``."""
    out = []
    for s in geometry.shapes:
        q = rr.Quaternion(xyzw=xyzw(s.quat))
        solid = rr.components.FillMode.Solid
        if s.kind == "box":
            arch = rr.Boxes3D(half_sizes=[s.size], centers=[s.pos], quaternions=[q],
                              colors=[s.rgba], fill_mode=solid)
        elif s.kind in ("sphere", "ellipsoid"):
            half = np.full(3, s.size[0]) if s.kind == "sphere" else s.size
            arch = rr.Ellipsoids3D(half_sizes=[half], centers=[s.pos], quaternions=[q],
                                   colors=[s.rgba], fill_mode=solid)
        elif s.kind == "capsule":
            # rerun's capsule runs from its translation along +z by `length`; MuJoCo's is centred.
            axis = _rotate(s.quat, np.array([0.0, 0.0, 1.0]))
            arch = rr.Capsules3D(lengths=[2 * s.size[1]], radii=[s.size[0]],
                                 translations=[s.pos - s.size[1] * axis], quaternions=[q],
                                 colors=[s.rgba], fill_mode=solid)
        elif s.kind == "cylinder":
            arch = rr.Cylinders3D(lengths=[2 * s.size[1]], radii=[s.size[0]], centers=[s.pos],
                                  quaternions=[q], colors=[s.rgba], fill_mode=solid)
        else:  # mesh
            v = np.array([_rotate(s.quat, p) for p in s.vertices]) + s.pos
            arch = rr.Mesh3D(vertex_positions=v, triangle_indices=s.faces, albedo_factor=s.rgba)
        out.append((f"geom/{s.name}", arch))
    return out


def geometry_statics(geometry: QuadGeometry) -> list[tuple[str, str, object, tuple[str, str]]]:
    """Each geom as the closest rerun primitive, static, in the quad's body frame, converted once
    for any number of quads: ``(geom/<name>, component, arrow array, (archetype, component type))``
    rows for :meth:`~quavmj.outputs.rerun.batch.Statics.add` under ``world/quad_<i>/``."""
    return [(sub, *c) for sub, arch in _archetypes(geometry) for c in components(arch)]


def _rotate(q_wxyz: NDArray, v: NDArray) -> NDArray:
    w, x, y, z = q_wxyz
    u = np.array([x, y, z])
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)

