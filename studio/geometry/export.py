"""Write a design's parts as STL (one per part, a folder or a zip), 3MF or GLB, atomically."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from typing import Literal, cast

import numpy as np
import trimesh
from manifold3d import Manifold

from studio.atomic import replace_folder, write_bytes_atomic
from studio.errors import ExportError
from studio.geometry.mesh import to_trimesh
from studio.geometry.parts import assembly

__all__ = ["MeshFormat", "assembly_bytes", "export_parts", "parts_3mf", "parts_zip"]

MeshFormat = Literal["stl", "3mf", "glb"]

# Display colours of the assembled hand (RGBA): NinjaFlex parts in white-blue, housing grey.
_COLOURS = {"palm": (225, 230, 240, 255), "housing": (110, 110, 120, 255)}
_FINGER_COLOUR = (200, 215, 235, 255)


def _stl(solid: Manifold) -> bytes:
    return cast(bytes, to_trimesh(solid).export(file_type="stl"))


def parts_zip(parts: dict[str, Manifold]) -> bytes:
    """A zip of one binary STL per part, named `<part>.stl`."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, solid in parts.items():
            zf.writestr(f"{name}.stl", _stl(solid))
    return buf.getvalue()


def parts_3mf(parts: dict[str, Manifold]) -> bytes:
    """One 3MF file holding each part as its own object (slicers import them as a plate)."""
    scene = trimesh.Scene()
    for name, solid in parts.items():
        scene.add_geometry(to_trimesh(solid), node_name=name, geom_name=name)
    return cast(bytes, scene.export(file_type="3mf"))


def assembly_bytes(parts: dict[str, Manifold], fmt: MeshFormat) -> bytes:
    """The assembled hand: STL as one merged solid; 3MF / GLB as a coloured multi-part scene."""
    if fmt == "stl":
        return _stl(assembly(parts))
    if fmt == "3mf":
        return parts_3mf(parts)
    scene = trimesh.Scene()
    for name, solid in parts.items():
        mesh = to_trimesh(solid)
        mesh.visual = trimesh.visual.ColorVisuals(
            mesh, vertex_colors=np.tile(_COLOURS.get(name, _FINGER_COLOUR), (len(mesh.vertices), 1))
        )
        # glTF is in metres.
        mesh.apply_scale(1e-3)
        scene.add_geometry(mesh, node_name=name, geom_name=name)
    return cast(bytes, scene.export(file_type="glb"))


def _write_folder(out: Path, blobs: dict[str, bytes]) -> list[Path]:
    """Write a per-part folder whole: `out` appears (or replaces a previous per-part export,
    a folder of `.stl` files only) with every file, or stays as it was."""
    with replace_folder(out, lambda entry: entry.is_file() and entry.suffix == ".stl") as tmp:
        for fname, data in blobs.items():
            write_bytes_atomic(tmp / fname, data)
    return [out / fname for fname in blobs]


def export_parts(assembled: dict[str, Manifold], printable: dict[str, Manifold],
                 fmt: MeshFormat, out: Path) -> list[Path]:
    """Write an export; returns the files written.

    stl: `out` ending in `.stl` gets the assembled hand; `.zip` gets one STL per printable
    part; any other path is a folder that receives one STL per printable part.
    3mf: `out` (must end in `.3mf`) holds every printable part. glb: the assembled scene.
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if fmt == "stl":
        if suffix == ".stl":
            return [write_bytes_atomic(out, assembly_bytes(assembled, "stl"))]
        if suffix == ".zip":
            return [write_bytes_atomic(out, parts_zip(printable))]
        if out.exists() and not out.is_dir():
            raise ExportError(f"--out {str(out)!r} exists and is not a folder")
        # Build every file first, then write the folder whole: a failure or a kill leaves
        # the folder as it was (a previous export is replaced in one step).
        blobs = {f"{name}.stl": _stl(solid) for name, solid in printable.items()}
        return _write_folder(out, blobs)
    if fmt == "3mf":
        if suffix != ".3mf":
            raise ExportError(f"--out {str(out)!r} must end in .3mf for --format 3mf")
        return [write_bytes_atomic(out, parts_3mf(printable))]
    if fmt == "glb":
        if suffix != ".glb":
            raise ExportError(f"--out {str(out)!r} must end in .glb for --format glb")
        return [write_bytes_atomic(out, assembly_bytes(assembled, "glb"))]
    raise ExportError(f"format {fmt!r} is not supported; allowed: stl, 3mf, glb, mjcf")
