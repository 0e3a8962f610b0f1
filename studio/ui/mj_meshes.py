"""MuJoCo geoms as triangle meshes in their body's frame, for drawing a model in viser."""

from __future__ import annotations

import mujoco
import numpy as np
import trimesh

__all__ = ["VISIBLE_GROUPS", "body_meshes", "geom_trimesh"]

VISIBLE_GROUPS = (0, 1, 2)
"""Geom groups drawn: scene (0), objects (1), the hand's visual class (2); not collision (3)."""
_G = mujoco.mjtGeom


def geom_trimesh(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    """Geom `g` as a mesh in its body frame [m], or None for a type we do not draw."""
    kind, size = int(model.geom_type[g]), model.geom_size[g]
    if kind == _G.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2 * size)
    elif kind == _G.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif kind == _G.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[16, 8])
    elif kind == _G.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    elif kind == _G.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(size)
    elif kind == _G.mjGEOM_PLANE:
        if size[0] <= 0 or size[1] <= 0:
            return None
        mesh = trimesh.creation.box(extents=(2 * size[0], 2 * size[1], 0.002))
        mesh.apply_translation((0, 0, -0.001))
    elif kind == _G.mjGEOM_MESH:
        m = int(model.geom_dataid[g])
        v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
        f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
        verts = model.mesh_vert[v0:v0 + nv].astype(float)
        faces = model.mesh_face[f0:f0 + nf].astype(np.int64)
        mesh = trimesh.Trimesh(verts, faces, process=False)
    else:
        return None
    tf = np.eye(4)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[g])
    tf[:3, :3] = rot.reshape(3, 3)
    tf[:3, 3] = model.geom_pos[g]
    mesh.apply_transform(tf)
    return mesh


def body_meshes(model: mujoco.MjModel, world_extent: float | None = None
                ) -> dict[int, list[tuple[trimesh.Trimesh, tuple]]]:
    """Visible geoms grouped by body: body id -> [(mesh in body frame, rgb)].

    `world_extent` [m] keeps only the world's planes, cut to that half-size (a compact table
    for a preview beside the CAD).
    """
    out: dict[int, list[tuple[trimesh.Trimesh, tuple]]] = {}
    for g in range(model.ngeom):
        if int(model.geom_group[g]) not in VISIBLE_GROUPS or model.geom_rgba[g][3] == 0:
            continue
        world = int(model.geom_bodyid[g]) == 0
        if world and world_extent is not None:
            if int(model.geom_type[g]) != _G.mjGEOM_PLANE or model.geom_size[g][0] <= 0:
                continue
            mesh = trimesh.creation.box(extents=(2 * world_extent, 2 * world_extent, 0.002))
            mesh.apply_translation(np.append(model.geom_pos[g][:2], -0.001))
            out.setdefault(0, []).append((mesh, tuple(int(255 * c) for c in
                                                     model.geom_rgba[g][:3])))
            continue
        mesh = geom_trimesh(model, g)
        if mesh is None:
            continue
        mat = int(model.geom_matid[g])
        rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
        rgb = tuple(int(255 * c) for c in rgba[:3])
        out.setdefault(int(model.geom_bodyid[g]), []).append((mesh, rgb))
    return out
