"""Print report of a design's parts: volume, mass, filament, bounding box, watertightness, crease
walls, whether any two fingers overlap (the interference check) and, given PrusaSlicer, the
print time and filament of each part sliced with its profile."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

from manifold3d import Manifold

from studio.design import Fingertip, HandDesign
from studio.geometry import dimensions as L
from studio.geometry.finger import finger
from studio.geometry.interference import interference
from studio.geometry.mesh import to_trimesh
from studio.geometry.parts import MATERIALS, PART_MATERIAL
from studio.geometry.slicing import SliceResult, filament_length_m, profile, slice_parts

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
    filament_solid_m: float
    """Filament that holds the solid volume, at the profile's diameter (1.75 mm) [m]: the part
    at 100 % infill, without skirt, supports or the profile's extrusion multiplier."""
    filament_sliced_m: float | None
    """Filament in PrusaSlicer's G-code with the part's profile (its perimeters and infill,
    the skirt, the extrusion multiplier) [m]; None when not sliced."""
    print_time_s: float | None
    """PrusaSlicer's estimated print time with the part's profile [s]; None when not sliced."""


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


def part_report(name: str, solid: Manifold, thinnest: float | None,
                sliced: SliceResult | None = None, fingertip: Fingertip | None = None
                ) -> PartReport:
    """The figures of one part in print orientation (`sliced`: its PrusaSlicer result)."""
    mesh = to_trimesh(solid)
    mat = MATERIALS[PART_MATERIAL[name]]
    diameter = float(profile(name, fingertip)["filament_diameter"])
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
        filament_solid_m=round(filament_length_m(solid.volume(), diameter), 2),
        filament_sliced_m=None if sliced is None else sliced.filament_m,
        print_time_s=None if sliced is None else sliced.print_time_s,
    )


def report(design: HandDesign, parts: dict[str, Manifold], segments: int = 32, *,
           slicer: str | None = None) -> dict:
    """The `studio export --report` document of `parts` (in print orientation).

    `interference` is `{"feasible", "message", "poses_deg", "overlaps"}`; the studio shows an
    infeasible design's message in red. With `slicer` (a PrusaSlicer executable) every part is
    sliced with its profile, which gives its print time and filament; `slicer` in the document
    is then the slicer's name and version, else None.
    """
    walls = crease_walls(design, segments)
    check = interference(design)
    thinnest = round(min(walls.values()), 3)
    sliced = slice_parts(parts, slicer, design.fingertip) if slicer else {}
    rows = [part_report(n, s, thinnest if n in ("index", "middle", "ring", "thumb") else None,
                        sliced.get(n), design.fingertip)
            for n, s in parts.items()]
    total = sum(r.mass_g for r in rows)
    filament = {}
    for material in dict.fromkeys(r.material for r in rows):
        mine = [r for r in rows if r.material == material]
        filament[material] = {"solid_m": _total([r.filament_solid_m for r in mine], 2),
                              "sliced_m": _total([r.filament_sliced_m for r in mine], 2)}
    return {
        "design": design.name,
        "densities_g_cm3": {m.name: m.density for m in MATERIALS.values()},
        "parts": [asdict(r) for r in rows],
        "crease_walls_mm": {k: round(v, 3) for k, v in walls.items()},
        "total_mass_g": round(total, 2),
        "filament_by_material": filament,
        "print_time_total_s": _total([r.print_time_s for r in rows], 0),
        "slicer": next(iter(sliced.values())).slicer if sliced else None,
        "interference": {**check.to_json(), "message": check.describe()},
    }


def _total(values: Sequence[float | None], digits: int) -> float | None:
    """Sum of `values`, None when any is None (a part not sliced)."""
    known = [v for v in values if v is not None]
    return round(sum(known), digits) if len(known) == len(values) else None
