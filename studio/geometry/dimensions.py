"""Where everything on the hand is: finger frames, joints, creases and tendon channels [mm].

The CAD builders and the MuJoCo model read the same numbers from here, so the printed part
and the simulated link agree by construction. Palm frame (docs/design-space.md): origin at the
middle of the wrist edge, +y toward the fingers, +x toward the index side, +z out of the palm
face on the grasping (palmar) side. The palm plate spans z in [-PALM_THICKNESS, 0].

Finger frame: origin at the MCP joint centre, +Y' along the straight finger toward the tip,
+Z' toward the finger pad (the side it flexes to), X' = Y' x Z' across the finger. The four
fingers share one geometry in this frame; only the frame differs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.design import FINGERS, HandDesign

__all__ = [
    "BACK_WALL",
    "CHANNEL_DIAMETER",
    "CREASE_GAP",
    "FINGER_CLEARANCE",
    "JOINT_RANGES",
    "MCP_GAP",
    "PALM_CORNER_RADIUS",
    "PALM_EDGE_RADIUS",
    "PALM_THICKNESS",
    "PHALANX_EDGE_RADIUS",
    "PLUG_LENGTH",
    "SOCKET_CLEARANCE",
    "SOCKET_WALL",
    "THUMB_BOSS_HEIGHT",
    "WEDGE_EDGE",
    "Channel",
    "FingerFrame",
    "channels",
    "finger_frame",
    "finger_frames",
    "joint_offsets",
    "mount_block",
    "neck_section",
    "tip_length",
    "tip_point",
    "web_thickness",
]

PALM_THICKNESS = 8.0
"""Palm plate thickness [mm]."""
FINGER_CLEARANCE = 1.0
"""Gap between a finger's back and the palm face, so a finger on the palm moves freely [mm]."""
MCP_GAP = 5.0
"""Length of the MCP neck (the two-way crease between mount and proximal phalanx) [mm]."""
CREASE_GAP = 4.0
"""Opening of the PIP and DIP V-creases at the pad face [mm]."""
PLUG_LENGTH = 10.0
"""Length of a finger's root plug that sits in its palm socket [mm]."""
SOCKET_CLEARANCE = 0.2
"""Clearance of the plug in its socket, per side [mm]."""
SOCKET_WALL = 3.0
"""Side and top wall of a finger mount around its socket [mm]."""
BACK_WALL = 5.0
"""Wall behind the socket, which the tendon channels turn down through [mm]."""
THUMB_BOSS_HEIGHT = PLUG_LENGTH
"""Height of the thumb mount above the palm face (its socket floor is the palm face) [mm]."""
CHANNEL_DIAMETER = 1.6
"""Tendon channel diameter: a 0.8 mm braided line with clearance [mm]."""
WEDGE_EDGE = 2.0
"""Thickness of the wedge fingertip's thin edge, flush with the pad face [mm]."""
PHALANX_EDGE_RADIUS = 2.0
"""(ours) Radius of the four long edges of the phalanx section (and of the tip's sides) [mm].

The MuJoCo collision boxes keep the square section: their edges stand (sqrt 2 - 1) x 2 =
0.83 mm outside the rounded CAD edge, inside the 1 mm the model follows the CAD by
(docs/cad.md)."""
PALM_CORNER_RADIUS = 4.0
"""Radius of the palm plate's corners seen from the palm face [mm]."""
PALM_EDGE_RADIUS = 2.0
"""(ours) Radius of the palm face's perimeter edge; the back face (against the housing) stays
flat at full width x height [mm]."""

JOINT_RANGES: dict[str, tuple[float, float]] = {
    # (ours) Ranges of the printed creases in NinjaFlex Edge 83A [deg]: the MCP neck bends
    # both ways; the PIP/DIP V-creases close at the pad and the soft material compresses on.
    "abd": (-20.0, 20.0),
    "mcp": (-10.0, 90.0),
    "pip": (0.0, 100.0),
    "dip": (0.0, 80.0),
}


def web_thickness(design: HandDesign) -> float:
    """Material left at the back of a PIP/DIP crease: 20% of the thickness, 2.4 to 4 mm [mm]."""
    return min(max(0.2 * design.finger_thickness, 2.4), 4.0)


def neck_section(design: HandDesign) -> tuple[float, float]:
    """(width, thickness) of the MCP neck: half the width, 45% of the thickness [mm]."""
    return 0.5 * design.finger_width, 0.45 * design.finger_thickness


def joint_offsets(design: HandDesign) -> dict[str, float]:
    """Distance of each joint (and the tip end) from the MCP along +Y' [mm]."""
    p, m, d = design.proximal_length, design.middle_length, design.distal_length
    return {"mcp": 0.0, "pip": p, "dip": p + m, "tip": p + m + d}


def tip_point(design: HandDesign) -> np.ndarray:
    """Fingertip reference point in the finger frame: the centre of the tip's end [mm].

    For the wedge that is the middle of its thin edge at the pad side.
    """
    length = joint_offsets(design)["tip"]
    z = 0.5 * (design.finger_thickness - WEDGE_EDGE) if design.fingertip == "wedge" else 0.0
    return np.array([0.0, length, z])


def mount_block(design: HandDesign, finger: str) -> tuple[np.ndarray, np.ndarray]:
    """Corners (lo, hi) of a finger's mount block on the palm, in that finger's frame [mm].

    The block surrounds the plug's socket with SOCKET_WALL (BACK_WALL behind a finger's
    socket, which the tendon bores turn down through) and reaches down to 1 mm above the
    plate's back face. The CAD's palm and the MuJoCo palm's collision boxes both use it.
    """
    w, t = design.finger_width, design.finger_thickness
    g, c, wall = 0.5 * MCP_GAP, SOCKET_CLEARANCE, SOCKET_WALL
    side, top = 0.5 * w + c + wall, 0.5 * t + c + wall
    bottom = -PALM_THICKNESS + 1.0 - finger_frame(design, finger).origin[2]
    if finger == "thumb":  # standing on the palm: the finger frame's -Y' points down
        return np.array([-side, bottom, -top]), np.array([side, -g, top])
    back = -g - PLUG_LENGTH - c - BACK_WALL
    return np.array([-side, back, bottom]), np.array([side, -g, top])


def tip_length(design: HandDesign) -> float:
    """Length along Y' of the shaped end of the distal phalanx, ending at the tip [mm].

    rounded: a half-ellipsoid dome, semi-axes (w/2, tip_length, t/2), tip_length = min(w, t)/2;
    wedge: the back face slopes from the full section to a WEDGE_EDGE thick edge on the pad
    side over half the distal length; flat: a square end whose pad and back edges are rounded
    with radius tip_length = min(3, t/4). The CAD (finger.py) and the MuJoCo collision
    shapes (model/hand.py) both read it from here.
    """
    w, t = design.finger_width, design.finger_thickness
    if design.fingertip == "rounded":
        return 0.5 * min(w, t)
    if design.fingertip == "wedge":
        return 0.5 * design.distal_length
    return min(3.0, 0.25 * t)


@dataclass(frozen=True)
class FingerFrame:
    """Pose of one finger's frame in the palm frame."""

    name: str
    """Finger name: index, middle, ring or thumb."""
    origin: np.ndarray
    """MCP joint centre in the palm frame [mm], shape (3,)."""
    rotation: np.ndarray
    """Columns X', Y', Z' of the finger frame in palm coordinates, shape (3, 3)."""

    def to_palm(self, local: np.ndarray) -> np.ndarray:
        """Map finger-frame points (..., 3) to the palm frame."""
        return np.asarray(local, dtype=float) @ self.rotation.T + self.origin

    def matrix(self) -> np.ndarray:
        """4x4 homogeneous transform finger -> palm [mm]."""
        out = np.eye(4)
        out[:3, :3] = self.rotation
        out[:3, 3] = self.origin
        return out


def finger_frame(design: HandDesign, finger: str) -> FingerFrame:
    """The frame of one finger (or the thumb) for a design."""
    x, y, yaw_deg = design.finger_base(finger)
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    if finger == "thumb":
        # The thumb stands on the palm face (+z) and flexes toward (-sin yaw, cos yaw, 0).
        y_axis = np.array([0.0, 0.0, 1.0])
        z_axis = np.array([-s, c, 0.0])
        origin = np.array([x, y, THUMB_BOSS_HEIGHT + 0.5 * MCP_GAP])
    else:
        # A finger lies on the palm face, tip along (-sin yaw, cos yaw, 0), flexing to +z.
        y_axis = np.array([-s, c, 0.0])
        z_axis = np.array([0.0, 0.0, 1.0])
        origin = np.array([x, y, FINGER_CLEARANCE + 0.5 * design.finger_thickness])
    x_axis = np.cross(y_axis, z_axis)
    return FingerFrame(finger, origin, np.column_stack([x_axis, y_axis, z_axis]))


def finger_frames(design: HandDesign) -> dict[str, FingerFrame]:
    return {f: finger_frame(design, f) for f in FINGERS}


@dataclass(frozen=True)
class Channel:
    """A tendon channel in the finger frame: a straight bore along Y'."""

    name: str
    """abd_pos, abd_neg (abduction-adduction pair), mcp_flex, or pip_dip_flex."""
    x: float
    """Position across the finger [mm]."""
    z: float
    """Position toward the pad [mm]."""
    end: float
    """Where the tendon is anchored, distance from the MCP along +Y' [mm]."""


def channels(design: HandDesign) -> tuple[Channel, ...]:
    """The four tendon channels of a finger (docs/model.md).

    The two abduction-adduction tendons run at the sides of the MCP neck and anchor in the
    proximal phalanx; the MCP flexion tendon runs on the pad side and anchors in the proximal
    phalanx; the DIP-PIP flexion tendon runs on the pad side through the whole finger.
    """
    w, t = design.finger_width, design.finger_thickness
    off = joint_offsets(design)
    side = 0.5 * w - 2.0
    pad = 0.5 * t - 2.0
    return (
        Channel("abd_pos", side, 0.0, 0.4 * off["pip"]),
        Channel("abd_neg", -side, 0.0, 0.4 * off["pip"]),
        Channel("mcp_flex", -2.5, pad, 0.6 * off["pip"]),
        Channel("pip_dip_flex", 2.5, pad, off["dip"] + 0.5 * design.distal_length),
    )
