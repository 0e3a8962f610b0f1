"""Manifold <-> trimesh conversion and mesh checks."""

from __future__ import annotations

import numpy as np
import trimesh
from manifold3d import Manifold

__all__ = ["to_trimesh"]


def to_trimesh(solid: Manifold) -> trimesh.Trimesh:
    """A trimesh of the solid's triangles [mm]; no merging or repair (it is already manifold)."""
    mesh = solid.to_mesh()
    verts = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]  # (V, 3)
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)  # (F, 3)
    return trimesh.Trimesh(vertices=verts, faces=faces, process=False)
