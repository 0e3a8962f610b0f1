"""Small solids the CAD builders share: axis-aligned boxes, bores, prisms, frame transforms."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from manifold3d import Manifold

__all__ = [
    "bore_segments",
    "bore_x",
    "bore_y",
    "bore_z",
    "box",
    "check_segments",
    "hull_points",
    "place",
]


def check_segments(segments: int) -> int:
    """Circular resolution must be a multiple of 4 so extreme points are exact vertices."""
    from studio.errors import DesignError

    if isinstance(segments, bool) or not isinstance(segments, int) or segments < 8 \
            or segments % 4:
        raise DesignError(
            f"circular resolution = {segments!r} is not allowed; use a multiple of 4, >= 8"
        )
    return segments


def bore_segments(segments: int) -> int:
    """Resolution of the small tendon and screw bores: half the part resolution, >= 8.

    A 1.6 mm bore prints the same at 16 or 32 facets; halving them halves the palm's boolean
    cost (see `studio bench cad`).
    """
    return max(8, (segments // 2) // 4 * 4)


def box(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float) -> Manifold:
    """Axis-aligned box spanning [x0, x1] x [y0, y1] x [z0, z1] [mm]."""
    return Manifold.cube((x1 - x0, y1 - y0, z1 - z0)).translate((x0, y0, z0))


def bore_z(x: float, y: float, z0: float, z1: float, radius: float, segments: int) -> Manifold:
    """Cylinder along z at (x, y) from z0 to z1."""
    return Manifold.cylinder(z1 - z0, radius, radius, segments).translate((x, y, z0))


def bore_y(x: float, z: float, y0: float, y1: float, radius: float, segments: int) -> Manifold:
    """Cylinder along y at (x, z) from y0 to y1."""
    cyl = Manifold.cylinder(y1 - y0, radius, radius, segments).rotate((-90.0, 0.0, 0.0))
    return cyl.translate((x, y0, z))


def bore_x(y: float, z: float, x0: float, x1: float, radius: float, segments: int) -> Manifold:
    """Cylinder along x at (y, z) from x0 to x1."""
    cyl = Manifold.cylinder(x1 - x0, radius, radius, segments).rotate((0.0, 90.0, 0.0))
    return cyl.translate((x0, y, z))


def hull_points(points: Sequence[Sequence[float]]) -> Manifold:
    """Convex hull of a point set."""
    return Manifold.hull_points(np.asarray(points, dtype=float).tolist())


def place(solid: Manifold, matrix: np.ndarray) -> Manifold:
    """Apply a 4x4 homogeneous transform (rotation + translation)."""
    return solid.transform(np.asarray(matrix, dtype=float)[:3, :4].tolist())
