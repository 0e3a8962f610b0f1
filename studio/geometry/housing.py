"""PLA motor housing under the palm for the 12 Dynamixel XC330-M288-T (20 x 34 x 26 mm) motors.

Three columns of four motors, standing 34 mm tall, pockets open at the bottom; a tendon slot
above each motor leads its line up to the palm's exits; four screw holes match the palm's.
"""

from __future__ import annotations

from manifold3d import Manifold, OpType

from studio.design import HandDesign
from studio.geometry import dimensions as L
from studio.geometry.palm import HOUSING_HOLE_DIAMETER, housing_holes
from studio.geometry.primitives import bore_segments, bore_z, box

__all__ = ["MOTOR_SIZE", "housing"]

MOTOR_SIZE = (26.0, 20.0, 34.0)
"""XC330 envelope as mounted: x, y, z [mm]."""
_CLEAR = 0.3  # pocket clearance per side [mm]
_PITCH = (32.0, 22.0)  # motor spacing along x and y; the 5.6 mm walls at x = +-16 take screws
_WALL, _TOP = 4.0, 3.0


def housing(design: HandDesign, segments: int = 32) -> Manifold:
    """The housing in the palm frame, its top against the palm's back face [mm]."""
    mx, my, mz = MOTOR_SIZE
    px, py = _PITCH
    yc = 0.5 * design.palm_height
    hx = px + 0.5 * mx + _CLEAR + _WALL
    hy = 1.5 * py + 0.5 * my + _CLEAR + _WALL
    z_top = -L.PALM_THICKNESS
    z_bot = z_top - _TOP - mz - 2 * _CLEAR
    shell = box(-hx, hx, yc - hy, yc + hy, z_bot, z_top)
    cuts = []
    n = bore_segments(segments)
    for i in (-1, 0, 1):
        for j in (-1.5, -0.5, 0.5, 1.5):
            x, y = i * px, yc + j * py
            cuts.append(box(x - 0.5 * mx - _CLEAR, x + 0.5 * mx + _CLEAR,
                            y - 0.5 * my - _CLEAR, y + 0.5 * my + _CLEAR,
                            z_bot - 1.0, z_top - _TOP))
            cuts.append(box(x - 4.0, x + 4.0, y - 2.0, y + 2.0, z_top - _TOP - 1.0, z_top + 1.0))
    for x, y in housing_holes(design):
        cuts.append(bore_z(x, y, z_bot - 1.0, z_top + 1.0, 0.5 * HOUSING_HOLE_DIAMETER, n))
    return shell - Manifold.batch_boolean(cuts, OpType.Add)
