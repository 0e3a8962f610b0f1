"""Design -> geometry: printable parts (manifold3d), exports, the MuJoCo model and objects.

Heavy submodules (MuJoCo model, objects) import lazily; import them by name.
"""

from __future__ import annotations

from studio.geometry.layout import FingerFrame, finger_frame, finger_frames
from studio.geometry.parts import DEFAULT_SEGMENTS, PART_NAMES, build_parts, print_parts

__all__ = [
    "DEFAULT_SEGMENTS",
    "PART_NAMES",
    "FingerFrame",
    "build_parts",
    "finger_frame",
    "finger_frames",
    "print_parts",
]
