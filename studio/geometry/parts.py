"""The printable parts of a design: palm, four fingers, motor housing; assembled or print-ready."""

from __future__ import annotations

from collections.abc import Iterable
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from manifold3d import Manifold, OpType

from studio.design import FINGERS, HandDesign
from studio.geometry import dimensions as L
from studio.geometry.finger import finger
from studio.geometry.housing import housing
from studio.geometry.palm import palm
from studio.geometry.primitives import place

__all__ = [
    "DEFAULT_SEGMENTS",
    "MATERIALS",
    "PART_NAMES",
    "Material",
    "assembly",
    "build_parts",
    "print_parts",
]

DEFAULT_SEGMENTS = 32
"""Default circular resolution of the CAD (facets of a full circle)."""
PART_NAMES: tuple[str, ...] = ("palm", *FINGERS, "housing")


@dataclass(frozen=True)
class Material:
    """A printing material."""

    name: str
    """Trade name."""
    density: float
    """Density [g/cm^3] from the maker's datasheet."""


MATERIALS: dict[str, Material] = {
    # NinjaTek NinjaFlex Edge 83A: 1.19 g/cm^3 (datasheet). PLA: 1.24 g/cm^3.
    "ninjaflex_edge": Material("NinjaFlex Edge 83A", 1.19),
    "pla": Material("PLA", 1.24),
}
PART_MATERIAL: dict[str, str] = {**{p: "ninjaflex_edge" for p in ("palm", *FINGERS)},
                                 "housing": "pla"}

def build_parts(design: HandDesign, segments: int = 32, *, with_housing: bool = True,
                pool: Executor | None = None) -> dict[str, Manifold]:
    """Every part in the palm frame, as mounted [mm].

    The finger is built once and placed four times: the fingers are identical by design.
    The palm (the most expensive part) and the housing build on `pool` meanwhile (None: two
    threads of a pool of this call's own); manifold3d releases the GIL in its booleans.
    """
    if pool is None:
        with ThreadPoolExecutor(max_workers=2, thread_name_prefix="cad") as own:
            return build_parts(design, segments, with_housing=with_housing, pool=own)
    palm_job = pool.submit(palm, design, segments)
    house_job = pool.submit(housing, design, segments) if with_housing else None
    local = finger(design, segments)
    parts: dict[str, Manifold] = {"palm": palm_job.result()}
    for f in FINGERS:
        parts[f] = place(local, L.finger_frame(design, f).matrix())
    if house_job is not None:
        parts["housing"] = house_job.result()
    return parts


def assembly(parts: dict[str, Manifold], names: Iterable[str] | None = None) -> Manifold:
    """The parts as one solid for display (overlapping designs merge)."""
    chosen = [parts[n] for n in (names or parts)]
    return Manifold.batch_boolean(chosen, OpType.Add)


def print_orientation(name: str, solid: Manifold, design: HandDesign) -> Manifold:
    """A part laid on the print bed (z >= 0, centred on x, y = 0).

    Fingers print on their back with the pad up (the creases open upward, no supports);
    the palm prints on its back face; the housing upside down, pockets opening upward.
    """
    if name in FINGERS:
        inv = np.linalg.inv(L.finger_frame(design, name).matrix())
        solid = place(solid, inv)
    elif name == "housing":
        solid = solid.rotate((180.0, 0.0, 0.0))
    x0, y0, z0, x1, y1, _ = solid.bounding_box()
    return solid.translate((-0.5 * (x0 + x1), -0.5 * (y0 + y1), -z0))


def print_parts(design: HandDesign, segments: int = 32) -> dict[str, Manifold]:
    """Every part in its print orientation."""
    return {n: print_orientation(n, s, design) for n, s in build_parts(design, segments).items()}
