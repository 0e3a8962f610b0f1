"""Design -> printable CAD: the hand's dimensions and frames [mm], its parts (manifold3d),
print report and STL/3MF/GLB export."""

from __future__ import annotations

from studio.geometry.dimensions import FingerFrame, finger_frame, finger_frames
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
