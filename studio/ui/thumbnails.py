"""Gallery thumbnails: the printable CAD of a design rasterized offscreen (numpy + Pillow),
cached by the design's parameter hash in its run folder (`RUN/thumbnails/<hash>.png`).

No GPU or GL context: the triangles are painted far to near with flat Lambert shading at
twice the size and downsampled (anti-aliasing). Every design is drawn at the same scale,
so a longer finger or a wider palm looks longer or wider beside its neighbours.
"""

from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from studio.atomic import write_bytes_atomic
from studio.design import HandDesign

__all__ = ["OUTLINE_COLOUR", "THUMB_DIR", "THUMB_SIZE", "design_hash", "render_thumbnail",
           "thumb_key", "thumbnail"]

THUMB_SIZE = (320, 150)
"""Thumbnail (width, height) [px]."""
THUMB_DIR = "thumbnails"
"""Folder of a run that caches its thumbnails."""
_MM_PER_PX = 0.85
"""Scale of every thumbnail [mm / px] at THUMB_SIZE: the largest hand of the box fits."""
_SEGMENTS = 16
_SUPER = 2
_BACKGROUND = (246, 247, 250)
_COLOURS = {"palm": (224, 212, 188), "finger": (120, 160, 214)}
_LIGHT = np.array([-0.25, 0.5, 0.83])
"""Light direction in camera coordinates (right, up, toward the viewer)."""
OUTLINE_COLOUR = (214, 40, 40)
"""The seed's outline drawn over a searched design's thumbnail (its visual diff)."""
_CENTRE = np.array([0.0, 108.0, 12.0])
"""Palm-frame point at the image centre [mm]: the middle of the largest hand of the box."""


def design_hash(parameters: Mapping[str, object]) -> str:
    """Short stable hash of a design's parameters (16 hex digits)."""
    text = json.dumps(dict(parameters), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def thumb_key(parameters: Mapping[str, object],
              seed: Mapping[str, object] | None = None) -> str:
    """The cache key of a thumbnail: the design's hash, and its seed's when the seed's
    outline is drawn over it."""
    if seed is None:
        return design_hash(parameters)
    return design_hash({"design": design_hash(parameters), "seed": design_hash(seed)})


def _view() -> np.ndarray:
    """Rows: image right, image up, toward the viewer, in the palm frame (3, 3).

    The hand lies on its back with the fingers pointing right; the camera looks down at the
    palm face from 50 degrees above the plate, from the index finger's side (the thumb,
    standing on the palm face, points up in the image).
    """
    tilt = np.radians(50.0)
    right = np.array([0.0, 1.0, 0.0])  # palm +y (toward the fingertips) -> image right
    toward = np.array([np.cos(tilt), 0.0, np.sin(tilt)])  # the viewer, over the palm face
    up = np.cross(toward, right)
    return np.vstack([right, up, toward])


def _triangles(design: HandDesign) -> list[tuple[str, np.ndarray]]:
    """(part name, its triangles (T, 3, 3) in camera coordinates [mm]) of the palm and
    fingers."""
    from studio.geometry.parts import build_parts

    rot = _view()
    out = []
    for name, solid in build_parts(design, _SEGMENTS, with_housing=False).items():
        mesh = solid.to_mesh()
        verts = np.asarray(mesh.vert_properties, dtype=float)[:, :3]  # (V, 3) [mm]
        tris = np.asarray(mesh.tri_verts, dtype=np.int64)  # (T, 3)
        out.append((name, ((verts - _CENTRE) @ rot.T)[tris]))
    return out


def render_thumbnail(design: HandDesign, size: tuple[int, int] = THUMB_SIZE,
                     outline: HandDesign | None = None) -> np.ndarray:
    """RGB image (H, W, 3) uint8 of the design's palm and fingers (no motor housing);
    `outline`: a design (the seed) whose silhouette is drawn over it in `OUTLINE_COLOUR`,
    so that a change of a millimetre or two shows as a gap between the two edges."""
    from PIL import Image, ImageChops, ImageDraw, ImageFilter

    w, h = size[0] * _SUPER, size[1] * _SUPER
    scale = _SUPER / (_MM_PER_PX * size[0] / THUMB_SIZE[0])  # px per mm

    def pixels(tri: np.ndarray) -> np.ndarray:
        px = np.empty((len(tri), 3, 2))
        px[:, :, 0] = w / 2 + tri[:, :, 0] * scale
        px[:, :, 1] = h / 2 - tri[:, :, 1] * scale
        return px

    polys, shades = [], []
    for name, tri in _triangles(design):
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(normal, axis=1)
        keep = (normal[:, 2] > 0) & (length > 1e-12)  # faces toward the viewer
        normal = normal[keep] / length[keep, None]
        tri = tri[keep]
        light = _LIGHT / np.linalg.norm(_LIGHT)
        lambert = 0.5 + 0.5 * np.clip(normal @ light, 0.0, 1.0)  # (T,)
        base = np.array(_COLOURS["palm" if name == "palm" else "finger"], dtype=float)
        polys.append(tri)
        shades.append(np.clip(base[None, :] * lambert[:, None], 0, 255))
    tri = np.concatenate(polys)  # (T, 3, 3)
    colour = np.concatenate(shades).astype(np.uint8)  # (T, 3)
    order = np.argsort(tri[:, :, 2].mean(axis=1))  # far to near
    px = pixels(tri)
    image = Image.new("RGB", (w, h), _BACKGROUND)
    draw = ImageDraw.Draw(image)
    for k in order:
        draw.polygon([tuple(p) for p in px[k]], fill=tuple(int(c) for c in colour[k]))
    if outline is not None:  # the seed's silhouette: its mask, less the mask shrunk
        mask = Image.new("L", (w, h), 0)
        paint = ImageDraw.Draw(mask)
        for _, seed_tri in _triangles(outline):
            for p in pixels(seed_tri):
                paint.polygon([tuple(q) for q in p], fill=255)
        edge = ImageChops.subtract(mask, mask.filter(ImageFilter.MinFilter(2 * _SUPER + 1)))
        image.paste(OUTLINE_COLOUR, (0, 0, w, h), edge)
    image = image.resize(size, Image.Resampling.LANCZOS)
    return np.asarray(image, dtype=np.uint8)


def thumbnail(run_dir: str | Path, parameters: Mapping[str, object],
              name: str = "design", seed: Mapping[str, object] | None = None) -> np.ndarray:
    """The cached thumbnail of a design of a run, rendering and caching it when missing
    (`seed`: the parameters of the seed whose outline is drawn over it)."""
    from PIL import Image

    path = Path(run_dir) / THUMB_DIR / f"{thumb_key(parameters, seed)}.png"
    if path.is_file():
        try:
            with Image.open(path) as img:
                return np.asarray(img.convert("RGB"), dtype=np.uint8)
        except OSError:
            pass  # a damaged cache file is rendered again
    rgb = render_thumbnail(HandDesign.from_parameters(dict(parameters), name=name),
                           outline=None if seed is None
                           else HandDesign.from_parameters(dict(seed), name="seed"))
    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG", optimize=True)
    try:
        write_bytes_atomic(path, buf.getvalue())
    except OSError:
        pass  # a run folder we may not write to: shown, not cached
    return rgb
