"""The 18 benchmark objects (6 shapes x 3 scales): MuJoCo primitives, masses, symmetry, meshes.

Conventions: object frame at the object's centre; at the identity orientation each object
rests on the table (`rest_height` above it): long axes (pen, barbell) along x, the ring's and
the board's thin axis along z, the cross3d standing on one arm. Sizes are in metres here;
`object_mesh` returns the printable solid in millimetres. `INSTANCES` is the stable order of
the one-hot object id: shapes alphabetically, each at scales 0.75, 1, 1.25.

Sizes at scale 1 (ours: docs/task-and-metric.md; sized for a DASH hand with ~100 mm fingers,
19 x 16 mm sections and an 84 mm palm). Masses (ours, benchmark v2): each instance is a
real print, mass = its solid volume x the stated effective density of its shape
(`DENSITY`, each between 0.3 and 2.5 g/cm3, what it is physically in `MATERIAL`), so mass
grows with scale cubed. Friction (`FRICTION`): sliding 1.0 for the grip tape the paper's
objects carry (its objects are "augmented with grip tape and foam tape"). The masses,
volumes and frictions of all 18 instances: `studio objects`.

| object  | shape at scale 1 [mm]                              | volume [cm3] | scripted grasp |
|---------|----------------------------------------------------|--------------|----------------|
| barbell | bar r 6 x 100 between plates r 18 x 12; 124 long   | 35.7         | bar, narrow    |
| board   | box 80 x 50 x 12, lying flat                       | 48.0         | across 50, wide |
| cross3d | three orthogonal bars 45 x 12 x 12 (span 45)       | 16.0         | arm ends, wide |
| pen     | capsule r 6 with a 110 cylinder (122 long)         | 13.3         | narrow         |
| ring    | 12 capsules r 6 on a circle r 25 (62 outer)        | 17.8         | across, wide   |
| sphere  | r 30                                               | 113.1        | equator, wide  |

Volumes at scale 1; "narrow" is the index-middle pinch, "wide" index-ring (`grasp_plan`).
cross3d is the smallest object (the paper's precision object), the pen the thinnest.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np
import trimesh
from manifold3d import Manifold, OpType

from studio.atomic import write_bytes_atomic
from studio.errors import ExportError, SimError

__all__ = [
    "DENSITY",
    "FRICTION",
    "INSTANCES",
    "MATERIAL",
    "OBJECTS",
    "SCALES",
    "ObjectInstance",
    "Primitive",
    "add_object",
    "export_object",
    "get_instance",
    "object_mesh",
    "symmetry_quats",
    "symmetry_rotations",
]

OBJECTS: tuple[str, ...] = ("barbell", "board", "cross3d", "pen", "ring", "sphere")
SCALES: tuple[float, ...] = (0.75, 1.0, 1.25)
PLA_DENSITY = 1.24
"""Density of solid PLA [g/cm3]."""
DENSITY: dict[str, float] = {
    "barbell": PLA_DENSITY,
    "board": 0.69,
    "cross3d": PLA_DENSITY,
    "pen": PLA_DENSITY,
    "ring": PLA_DENSITY,
    "sphere": 0.42,
}
"""Effective density of each shape's print [g/cm3] (`MATERIAL` says what it is); every
instance's mass is its volume times this, so mass grows with scale cubed."""
MATERIAL: dict[str, str] = {
    "barbell": "PLA, 100 % infill (solid)",
    "board": "PLA, 40 % infill, 3 walls of 0.4 mm (1.2 mm shell)",
    "cross3d": "PLA, 100 % infill (solid)",
    "pen": "PLA, 100 % infill (solid)",
    "ring": "PLA, 100 % infill (solid)",
    "sphere": "PLA, 25 % infill, 3 walls of 0.4 mm (1.2 mm shell)",
}
"""What each shape's print is. Solid PLA is 1.24 g/cm3; a sparse print's effective density
is (shell + infill x interior) / volume x 1.24 at scale 1: board 1.2 mm shell 26 % of the
volume, 0.26 + 0.4 x 0.74 = 0.56 of solid = 0.69; sphere shell 11.5 %, 0.115 + 0.25 x 0.885
= 0.34 of solid = 0.42. At scales 0.75 and 1.25 the shell fraction changes by
a few percent; the model keeps the density, so mass is exactly volume x density."""
FRICTION = (1.0, 0.005, 0.0001)
"""Object friction, every shape: sliding [-] 1.0 (grip tape on the print, as on the paper's
objects), torsional [m], rolling [m]."""
RING_SEGMENTS = 12
"""Capsules in the ring's loop."""

PrimitiveKind = Literal["box", "sphere", "capsule", "cylinder"]


@dataclass(frozen=True)
class Primitive:
    """One MuJoCo primitive of an object, in the object frame."""

    kind: PrimitiveKind
    """Geom type."""
    size: tuple[float, ...]
    """MuJoCo geom size [m]: box half-extents; sphere (radius,); capsule and cylinder
    (radius, half-length of the straight part) along the primitive's local z."""
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Centre in the object frame [m]."""
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    """Orientation in the object frame (w, x, y, z)."""

    def volume(self) -> float:
        """Volume [m^3]."""
        s = self.size
        if self.kind == "box":
            return 8.0 * s[0] * s[1] * s[2]
        if self.kind == "sphere":
            return 4.0 / 3.0 * math.pi * s[0] ** 3
        cyl = math.pi * s[0] ** 2 * 2.0 * s[1]
        return cyl + (4.0 / 3.0 * math.pi * s[0] ** 3 if self.kind == "capsule" else 0.0)


@dataclass(frozen=True)
class ObjectInstance:
    """One object at one scale: its primitives, mass, friction and symmetry."""

    name: str
    """Shape: one of `OBJECTS`."""
    scale: float
    """Uniform scale: one of `SCALES`."""
    index: int
    """Position in `INSTANCES` (the one-hot object id)."""
    dimensions: tuple[tuple[str, float], ...]
    """Named dimensions [m] (see the module table)."""
    parts: tuple[Primitive, ...]
    """Collision and visual primitives in the object frame."""
    mass: float
    """Mass [kg]: `volume` x `density`."""
    rest_height: float
    """Height of the object frame above the table top when resting at identity [m]."""
    symmetry: tuple[tuple[float, float, float, float], ...]
    """Discrete rotations (object frame, w x y z) mapping the object onto itself, identity first."""
    axis: tuple[float, float, float] | None
    """Axis (object frame) of a continuous rotational symmetry, or None."""
    full_symmetry: bool = False
    """True for the sphere: every rotation maps it onto itself (rotation error is 0)."""
    friction: tuple[float, float, float] = FRICTION
    """Sliding [-], torsional [m] and rolling [m] friction."""
    volume: float = 0.0
    """Solid volume of the primitives, overlaps counted once [m^3]."""
    density: float = 0.0
    """Effective density of the print [kg/m^3] (`DENSITY` of the shape x 1000)."""

    @property
    def key(self) -> str:
        """Short id such as `pen_1.25`."""
        return f"{self.name}_{self.scale:g}"

    @property
    def extent(self) -> np.ndarray:
        """Half extents of the bounding box at identity, about the object frame [m], (3,)."""
        return np.max([_half_extent(p) for p in self.parts], axis=0)


def _half_extent(p: Primitive) -> np.ndarray:
    """Half extents of a primitive's bounding box about the object frame's origin [m]."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.array(p.quat))
    r = rot.reshape(3, 3)
    if p.kind == "box":
        half = np.abs(r) @ np.array(p.size)
    elif p.kind == "sphere":
        half = np.full(3, p.size[0])
    else:
        a = np.abs(r[:, 2])
        side = p.size[0] * (1.0 if p.kind == "capsule" else np.sqrt(np.clip(1 - a**2, 0, 1)))
        half = a * p.size[1] + side
    return np.abs(np.array(p.pos)) + half


def _rot_quat(axis: str, angle: float) -> tuple[float, float, float, float]:
    v = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}[axis]
    c, s = math.cos(0.5 * angle), math.sin(0.5 * angle)
    return (c, s * v[0], s * v[1], s * v[2])


_ALONG_X = _rot_quat("y", 0.5 * math.pi)  # turns a primitive's local z onto the object's x
_IDENT = (1.0, 0.0, 0.0, 0.0)
_FLIPS = (_rot_quat("x", math.pi), _rot_quat("y", math.pi), _rot_quat("z", math.pi))


def _cube_group() -> tuple[tuple[float, float, float, float], ...]:
    """The 24 rotations of a cube (signed permutation matrices with det +1), identity first."""
    out: list[tuple[float, float, float, float]] = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            for row, (col, sg) in enumerate(zip(perm, signs, strict=True)):
                m[row, col] = sg
            if np.linalg.det(m) > 0:
                q = np.zeros(4)
                mujoco.mju_mat2Quat(q, m.ravel())
                out.append((float(q[0]), float(q[1]), float(q[2]), float(q[3])))
    out.sort(key=lambda q: -q[0])
    return tuple(out)


def _build(name: str, s: float, index: int) -> ObjectInstance:
    mm = 1e-3 * s
    sym: tuple[tuple[float, float, float, float], ...] = (_IDENT,)
    axis: tuple[float, float, float] | None = None
    full = False
    dims: tuple[tuple[str, float], ...]
    if name == "barbell":
        r_bar, gap, r_plate, t_plate = 6 * mm, 100 * mm, 18 * mm, 12 * mm
        x_plate = 0.5 * gap + 0.5 * t_plate
        parts = [Primitive("capsule", (r_bar, x_plate), quat=_ALONG_X)]
        parts += [Primitive("cylinder", (r_plate, 0.5 * t_plate), (sx * x_plate, 0.0, 0.0),
                            _ALONG_X) for sx in (-1.0, 1.0)]
        dims = (("bar_radius", r_bar), ("bar_length", gap), ("plate_radius", r_plate),
                ("plate_thickness", t_plate))
        volume = math.pi * r_bar**2 * gap + 2 * math.pi * r_plate**2 * t_plate
        rest, sym, axis = r_plate, (_IDENT, _FLIPS[2]), (1.0, 0.0, 0.0)
    elif name == "board":
        half = (40 * mm, 25 * mm, 6 * mm)
        parts = [Primitive("box", half)]
        dims = (("length", 2 * half[0]), ("width", 2 * half[1]), ("thickness", 2 * half[2]))
        volume, rest, sym = parts[0].volume(), half[2], (_IDENT, *_FLIPS)
    elif name == "cross3d":
        span, side = 45 * mm, 12 * mm
        parts = [Primitive("box", tuple(0.5 * span if i == k else 0.5 * side for i in range(3)))
                 for k in range(3)]
        dims = (("span", span), ("bar_section", side))
        volume = 3 * span * side**2 - 2 * side**3
        rest, sym = 0.5 * span, _cube_group()
    elif name == "pen":
        r, length = 6 * mm, 110 * mm
        parts = [Primitive("capsule", (r, 0.5 * length), quat=_ALONG_X)]
        dims = (("radius", r), ("cylinder_length", length), ("length", length + 2 * r))
        volume, rest = parts[0].volume(), r
        sym, axis = (_IDENT, _FLIPS[2]), (1.0, 0.0, 0.0)
    elif name == "ring":
        big, r = 25 * mm, 6 * mm
        parts = []
        for k in range(RING_SEGMENTS):
            a0, a1 = (2 * math.pi * k / RING_SEGMENTS, 2 * math.pi * (k + 1) / RING_SEGMENTS)
            mid = 0.5 * (a0 + a1)
            chord = 2 * big * math.sin(0.5 * (a1 - a0))
            centre = (big * math.cos(0.5 * (a1 - a0)) * math.cos(mid),
                      big * math.cos(0.5 * (a1 - a0)) * math.sin(mid), 0.0)
            # Local z along the chord: rotate about x by 90 deg (z -> -y), then about z.
            q = np.zeros(4)
            mujoco.mju_mulQuat(q, np.array(_rot_quat("z", mid)),
                               np.array(_rot_quat("x", 0.5 * math.pi)))
            parts.append(Primitive("capsule", (r, 0.5 * chord), centre,
                                   tuple(float(v) for v in q)))  # type: ignore[arg-type]
        dims = (("major_radius", big), ("tube_radius", r), ("outer_diameter", 2 * (big + r)))
        volume = 2 * math.pi**2 * big * r**2
        rest, sym, axis = r, (_IDENT, _FLIPS[0]), (0.0, 0.0, 1.0)
    elif name == "sphere":
        r = 30 * mm
        parts = [Primitive("sphere", (r,))]
        dims = (("radius", r),)
        volume, rest, full = parts[0].volume(), r, True
    else:  # pragma: no cover - guarded by OBJECTS
        raise SimError(f"unknown object {name!r}; allowed: {', '.join(OBJECTS)}")
    density = 1e3 * DENSITY[name]  # g/cm3 -> kg/m^3
    return ObjectInstance(name, s, index, dims, tuple(parts), volume * density, rest, sym,
                          axis, full, volume=volume, density=density)


INSTANCES: tuple[ObjectInstance, ...] = tuple(
    _build(n, s, i) for i, (n, s) in enumerate(itertools.product(OBJECTS, SCALES))
)
"""All 18 instances; `INSTANCES[i].index == i` is the one-hot id used by the task."""


def get_instance(name: str, scale: float = 1.0) -> ObjectInstance:
    """The instance of shape `name` at `scale`; SimError names the allowed values."""
    if name not in OBJECTS:
        raise SimError(f"unknown object {name!r}; allowed: {', '.join(OBJECTS)}")
    for inst in INSTANCES:
        if inst.name == name and math.isclose(inst.scale, float(scale)):
            return inst
    raise SimError(f"object scale {scale!r} is not allowed for {name}; allowed: "
                   f"{', '.join(f'{v:g}' for v in SCALES)}")


def symmetry_quats(instance: ObjectInstance) -> np.ndarray:
    """Discrete symmetry rotations (object frame) as quaternions (w, x, y, z), shape (K, 4)."""
    return np.array(instance.symmetry, dtype=float)


def symmetry_rotations(instance: ObjectInstance) -> np.ndarray:
    """Discrete symmetry rotations (object frame) as matrices, shape (K, 3, 3).

    Together with `instance.axis` (a continuous rotation about it is free as well) and
    `instance.full_symmetry` they define the symmetry-aware rotation error.
    """
    out = np.zeros((len(instance.symmetry), 9))
    for k, q in enumerate(instance.symmetry):
        mujoco.mju_quat2Mat(out[k], np.array(q))
    return out.reshape(-1, 3, 3)


_GEOM = {"box": mujoco.mjtGeom.mjGEOM_BOX, "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
         "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER}
_RGBA = {"barbell": (0.85, 0.45, 0.2, 1), "board": (0.7, 0.55, 0.35, 1),
         "cross3d": (0.3, 0.7, 0.4, 1), "pen": (0.25, 0.35, 0.8, 1),
         "ring": (0.8, 0.7, 0.2, 1), "sphere": (0.8, 0.25, 0.3, 1)}


def add_object(parent: mujoco.MjsBody, instance: ObjectInstance,
               pos: tuple[float, float, float] | None = None,
               quat: tuple[float, float, float, float] = _IDENT,
               name: str = "object") -> mujoco.MjsBody:
    """Add the instance as a free body `name` (joint `name_free`, geoms `name_0..`).

    `pos` defaults to resting on a table top at z = 0 at the origin. Each geom's density is
    chosen so that the body's mass is exactly `instance.mass`.
    """
    if pos is None:
        pos = (0.0, 0.0, instance.rest_height)
    body = parent.add_body(name=name, pos=list(pos), quat=list(quat))
    body.add_freejoint(name=f"{name}_free")
    density = instance.mass / sum(p.volume() for p in instance.parts)
    for k, p in enumerate(instance.parts):
        size = list(p.size) + [0.0] * (3 - len(p.size))
        body.add_geom(name=f"{name}_{k}", type=_GEOM[p.kind], size=size, pos=list(p.pos),
                      quat=list(p.quat), density=density, friction=list(instance.friction),
                      condim=4, rgba=list(_RGBA[instance.name]))
    return body


def _solid(p: Primitive, segments: int) -> Manifold:
    """One primitive as a manifold in mm, in the object frame."""
    s = [1e3 * v for v in p.size]
    if p.kind == "box":
        local = Manifold.cube((2 * s[0], 2 * s[1], 2 * s[2]), center=True)
    elif p.kind == "sphere":
        local = Manifold.sphere(s[0], segments)
    elif p.kind == "cylinder":
        local = Manifold.cylinder(2 * s[1], s[0], s[0], segments, center=True)
    else:
        ball = Manifold.sphere(s[0], segments)
        local = Manifold.batch_hull([ball.translate((0.0, 0.0, z)) for z in (-s[1], s[1])])
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.array(p.quat))
    mat = np.column_stack([rot.reshape(3, 3), 1e3 * np.array(p.pos)])
    return local.transform(mat.tolist())


def object_mesh(name: str, scale: float = 1.0, segments: int = 48) -> trimesh.Trimesh:
    """The printable object [mm]: a watertight union of the same primitives, resting on z = 0."""
    inst = get_instance(name, scale)
    solid = Manifold.batch_boolean([_solid(p, segments) for p in inst.parts], OpType.Add)
    mesh = solid.to_mesh()
    verts = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    verts[:, 2] += 1e3 * inst.rest_height
    return trimesh.Trimesh(vertices=verts, faces=np.asarray(mesh.tri_verts, dtype=np.int64),
                           process=False)


def export_object(name: str, scale: float, path: str | Path) -> Path:
    """Write the printable object as STL or 3MF (by the suffix of `path`), atomically."""
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in ("stl", "3mf"):
        raise ExportError(f"object export {str(path)!r}: unknown format {path.suffix!r}; "
                          "allowed: .stl, .3mf")
    data = object_mesh(name, scale).export(file_type=fmt)
    if not isinstance(data, bytes):  # pragma: no cover - trimesh returns bytes for both
        raise ExportError(f"object export {str(path)!r}: the {fmt} writer returned no bytes")
    return write_bytes_atomic(path, data)
