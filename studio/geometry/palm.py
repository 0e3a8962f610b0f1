"""The palm plate with finger mounts, the thumb mount, tendon exits and housing screw holes.

Mounts sit where `layout.finger_frame` puts each finger. A mount whose base lies off the plate
(v6: bases at y = 84 on a 74 mm palm) is bridged to the plate by the convex hull of the mount
and a copy of it moved onto the plate, so the palm stays one solid.
"""

from __future__ import annotations

import math

import numpy as np
from manifold3d import CrossSection, Manifold, OpType

from studio.design import FINGERS, HandDesign
from studio.geometry import dimensions as L
from studio.geometry.primitives import bore_segments, bore_z, box, place

__all__ = ["HOUSING_HOLE_DIAMETER", "housing_holes", "palm", "plate"]

HOUSING_HOLE_DIAMETER = 3.2
"""Clearance hole for the M3 screws that fix the palm to the motor housing [mm]."""
_EXIT_COUNTERBORE = 3.0  # diameter of the tendon exit counterbore on the back face [mm]
_BRIDGE_MARGIN = 6.0  # how far inside the plate edge a bridged mount's copy lands [mm]


def housing_holes(design: HandDesign) -> list[tuple[float, float]]:
    """(x, y) of the four housing screw holes, in the wall between motor columns [mm]."""
    yc = 0.5 * design.palm_height
    return [(sx * 16.0, yc + sy * 18.0) for sx in (-1, 1) for sy in (-1, 1)]


def _mount(design: HandDesign, finger: str) -> tuple[Manifold, Manifold, Manifold]:
    """(mount block, socket, straight-finger clearance envelope) in the finger frame."""
    hw, ht = 0.5 * design.finger_width, 0.5 * design.finger_thickness
    g, c = 0.5 * L.MCP_GAP, L.SOCKET_CLEARANCE
    lo, hi = L.mount_block(design, finger)
    block = box(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])
    socket = box(-hw - c, hw + c, -g - L.PLUG_LENGTH - c, -g + 1.0, -ht - c, ht + c)
    tip = L.joint_offsets(design)["tip"]
    envelope = box(-hw - 0.5, hw + 0.5, -g, tip + 5.0, -ht - 0.5, ht + 0.5)
    return block, socket, envelope


def _bridge(design: HandDesign, block: Manifold) -> Manifold | None:
    """Hull of a mount and its copy moved onto the plate, or None when it already is on it."""
    (x0, y0, _, x1, y1, _) = block.bounding_box()
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    hw, h = 0.5 * design.palm_width, design.palm_height
    tx = float(np.clip(cx, -hw + _BRIDGE_MARGIN, hw - _BRIDGE_MARGIN))
    ty = float(np.clip(cy, _BRIDGE_MARGIN, h - _BRIDGE_MARGIN))
    inside = x0 >= -hw and x1 <= hw and y0 >= 0.0 and y1 <= h
    if inside:
        return None
    return Manifold.batch_hull([block, block.translate((tx - cx, ty - cy, 0.0))])


def _channel_paths(design: HandDesign, finger: str, segments: int) -> list[Manifold]:
    """Tendon bores from the socket floor to countersunk exits on the back face (palm frame).

    A finger's bore runs straight from the socket's back face, down and back through the
    wall behind the socket, to the back of the palm: one straight solid per tendon, which
    keeps the booleans cheap. The thumb's bores run straight down.
    """
    frame = L.finger_frame(design, finger)
    g = 0.5 * L.MCP_GAP
    r = 0.5 * L.CHANNEL_DIAMETER
    n = bore_segments(segments)
    socket_back = -g - L.PLUG_LENGTH - L.SOCKET_CLEARANCE
    out = []
    for ch in L.channels(design):
        top = frame.to_palm(np.array([ch.x, socket_back + 0.5, ch.z]))
        exit_local = np.array([ch.x, socket_back - 0.5 * L.BACK_WALL, ch.z])
        bottom = frame.to_palm(exit_local) if finger != "thumb" else top.copy()
        bottom[2] = -L.PALM_THICKNESS
        out.append(_exit_bore(bottom, top, r, n))
    return out


def _exit_bore(bottom: np.ndarray, top: np.ndarray, r: float, segments: int) -> Manifold:
    """A straight bore from `bottom` (on the back face) to `top`, countersunk at the exit.

    One revolved solid: coaxial cylinders with shared facets are slow in booleans.
    """
    axis = top - bottom
    length = float(np.linalg.norm(axis))
    rc = 0.5 * _EXIT_COUNTERBORE
    profile = [(0.0, -1.0), (rc, -1.0), (rc, 0.0), (r, rc - r), (r, length), (0.0, length)]
    bore = Manifold.revolve(CrossSection([profile]), segments)
    u = axis / length
    tilt = np.degrees(np.arccos(np.clip(u[2], -1.0, 1.0)))
    heading = np.degrees(np.arctan2(u[1], u[0]))
    return bore.rotate((0.0, float(tilt), 0.0)).rotate((0.0, 0.0, float(heading))) \
        .translate(tuple(bottom))


def _corner_puck(segments: int) -> Manifold:
    """One corner of the plate: a disc of radius PALM_CORNER_RADIUS from the back face to the
    palm face, its top edge rounded with PALM_EDGE_RADIUS (a revolved profile)."""
    rr, re, tp = L.PALM_CORNER_RADIUS, L.PALM_EDGE_RADIUS, L.PALM_THICKNESS
    n = bore_segments(segments) // 4  # a 2 mm edge needs no more (as the small bores)
    arc = [(rr - re + re * math.cos(0.5 * math.pi * i / n), -re + re * math.sin(
        0.5 * math.pi * i / n)) for i in range(n + 1)]
    profile = [(0.0, -tp), (rr, -tp), *arc, (0.0, 0.0)]
    return Manifold.revolve(CrossSection([profile]), segments)


def plate(design: HandDesign, segments: int = 32) -> Manifold:
    """The palm plate: width x height x PALM_THICKNESS with rounded corners and a rounded
    palm-face edge; the back face is flat and spans the full width x height [mm]."""
    hw, h, rr = 0.5 * design.palm_width, design.palm_height, L.PALM_CORNER_RADIUS
    puck = _corner_puck(segments)
    corners = [(sx * (hw - rr), y) for sx in (-1, 1) for y in (rr, h - rr)]
    return Manifold.batch_hull([puck.translate((x, y, 0.0)) for x, y in corners])


def palm(design: HandDesign, segments: int = 32) -> Manifold:
    """The printable palm in the palm frame [mm]."""
    tp = L.PALM_THICKNESS
    solids: list[Manifold] = [plate(design, segments)]
    cuts: list[Manifold] = []
    for f in FINGERS:
        m = L.finger_frame(design, f).matrix()
        block, socket, envelope = (place(s, m) for s in _mount(design, f))
        solids.append(block)
        bridge = _bridge(design, block)
        if bridge is not None:
            solids.append(bridge)
        cuts += [socket, envelope, *_channel_paths(design, f, segments)]
    for x, y in housing_holes(design):
        cuts.append(bore_z(x, y, -tp - 1.0, 1.0, 0.5 * HOUSING_HOLE_DIAMETER,
                           bore_segments(segments)))
    body = Manifold.batch_boolean(solids, OpType.Add)
    return body - Manifold.batch_boolean(cuts, OpType.Add)


