"""Print report of a design's parts: volume, mass, bounding box, watertightness, crease walls,
and whether any two fingers overlap (the interference check)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from manifold3d import Manifold

from studio.design import HandDesign
from studio.geometry import dimensions as L
from studio.geometry.finger import finger
from studio.geometry.interference import interference
from studio.geometry.mesh import to_trimesh
from studio.geometry.parts import MATERIALS, PART_MATERIAL

__all__ = ["PartReport", "crease_walls", "part_report", "report"]


@dataclass(frozen=True)
class PartReport:
    """Printing figures of one part."""

    name: str
    """Part name (palm, index, middle, ring, thumb, housing)."""
    material: str
    """Material it prints in."""
    volume_cm3: float
    """Solid volume [cm^3]."""
    mass_g: float
    """Mass at the material's density [g]."""
    bbox_mm: tuple[float, float, float]
    """Extents of the bounding box in print orientation (x, y on the bed, z up) [mm]."""
    watertight: bool
    """Every edge shared by exactly two triangles (checked by trimesh on the exported mesh)."""
    winding_consistent: bool
    """Triangle orientation agrees across edges (trimesh)."""
    triangles: int
    """Triangle count."""
    thinnest_crease_mm: float | None
    """Thinnest material across the finger's creases, measured by slicing [mm]; fingers only."""


def crease_walls(design: HandDesign, segments: int = 32) -> dict[str, float]:
    """Material left at each crease, measured on the finger solid [mm].

    The finger is sliced across its axis at each joint centre: the MCP neck's thinner side,
    and the back web left under the PIP and DIP V-grooves.
    """
    # Rotate +90 deg about x so the finger axis Y' becomes z; section y is then -Z'.
    upright = finger(design, segments).rotate((90.0, 0.0, 0.0))
    out = {}
    for joint, at in L.joint_offsets(design).items():
        if joint == "tip":
            continue
        x0, y0, x1, y1 = upright.slice(at).bounds()
        out[joint] = float(min(x1 - x0, y1 - y0))
    return out


def part_report(name: str, solid: Manifold, thinnest: float | None) -> PartReport:
    mesh = to_trimesh(solid)
    mat = MATERIALS[PART_MATERIAL[name]]
    vol_cm3 = solid.volume() / 1000.0
    x0, y0, z0, x1, y1, z1 = solid.bounding_box()
    return PartReport(
        name=name,
        material=mat.name,
        volume_cm3=round(vol_cm3, 3),
        mass_g=round(vol_cm3 * mat.density, 2),
        bbox_mm=(round(x1 - x0, 2), round(y1 - y0, 2), round(z1 - z0, 2)),
        watertight=bool(mesh.is_watertight),
        winding_consistent=bool(mesh.is_winding_consistent),
        triangles=int(len(mesh.faces)),
        thinnest_crease_mm=thinnest,
    )


def report(design: HandDesign, parts: dict[str, Manifold], segments: int = 32) -> dict:
    """The `studio export --report` document.

    `interference` is `{"feasible", "message", "poses_deg", "overlaps"}`; the studio shows an
    infeasible design's message in red.
    """
    walls = crease_walls(design, segments)
    check = interference(design)
    thinnest = round(min(walls.values()), 3)
    rows = [part_report(n, s, thinnest if n in ("index", "middle", "ring", "thumb") else None)
            for n, s in parts.items()]
    total = sum(r.mass_g for r in rows)
    return {
        "design": design.name,
        "densities_g_cm3": {m.name: m.density for m in MATERIALS.values()},
        "parts": [asdict(r) for r in rows],
        "crease_walls_mm": {k: round(v, 3) for k, v in walls.items()},
        "total_mass_g": round(total, 2),
        "interference": {**check.to_json(), "message": check.describe()},
    }


