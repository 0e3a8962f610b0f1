"""One DASH finger in its own frame: plug, MCP neck, three phalanges, creases, tendon bores, tip.

All four fingers (thumb included) print from this one part. Frame and dimensions come from
`studio.geometry.dimensions`: origin at the MCP centre, +Y' toward the tip, +Z' toward the pad.
The phalanges and the tip have a rounded-rectangle section (`PHALANX_EDGE_RADIUS` at the four
long edges); the plug stays square so it keys in its socket.
"""

from __future__ import annotations

import math

from manifold3d import CrossSection, Manifold

from studio.design import HandDesign
from studio.geometry import dimensions as L
from studio.geometry.primitives import (
    bore_segments,
    bore_x,
    bore_y,
    box,
    check_segments,
    hull_points,
)

__all__ = ["crease_cut", "envelope", "finger", "fingertip", "section_prism"]


def section_prism(design: HandDesign, y0: float, y1: float, segments: int) -> Manifold:
    """The rounded-rectangle phalanx section (w x t, corner radius PHALANX_EDGE_RADIUS)
    extruded along Y' from y0 to y1 [mm]. Each corner is a quarter circle at the small-bore
    resolution (`bore_segments`: a 2 mm radius needs no more), an even number of edges, so the
    section's extreme points and its 45-degree points are exact vertices."""
    hw, ht = 0.5 * design.finger_width, 0.5 * design.finger_thickness
    r = L.PHALANX_EDGE_RADIUS
    n = bore_segments(segments) // 4
    pts = []
    for k, (cx, cz) in enumerate(((hw - r, ht - r), (-hw + r, ht - r), (-hw + r, -ht + r),
                                  (hw - r, -ht + r))):
        for i in range(n + 1):
            a = 0.5 * math.pi * (k + i / n)
            pts.append((cx + r * math.cos(a), cz + r * math.sin(a)))
    # Extrusion runs along +z; rotating -90 deg about x takes z to +Y' (and the section's y to
    # -Z', which the symmetric section does not mind).
    prism = Manifold.extrude(CrossSection([pts]), y1 - y0).rotate((-90.0, 0.0, 0.0))
    return prism.translate((0.0, y0, 0.0))


def crease_cut(design: HandDesign, at: float) -> Manifold:
    """V-groove across the pad side at `at` along Y': opens CREASE_GAP at the pad face and
    leaves `web_thickness` of material at the back (the living hinge)."""
    w, t = design.finger_width, design.finger_thickness
    depth = t - L.web_thickness(design)
    over = 1.0  # the cutter pokes 1 mm out of the pad face, keeping the same flank slope
    half = 0.5 * L.CREASE_GAP * (depth + over) / depth
    apex_z, top_z = -0.5 * t + L.web_thickness(design), 0.5 * t + over
    pts = []
    for x in (-0.5 * w - 1.0, 0.5 * w + 1.0):
        pts += [(x, at, apex_z), (x, at - half, top_z), (x, at + half, top_z)]
    return hull_points(pts)


def fingertip(design: HandDesign, segments: int) -> tuple[Manifold, float]:
    """The tip solid and the length it covers at the end of the distal phalanx [mm].

    rounded: half-ellipsoid dome; wedge: the back slopes down to a 2 mm edge on the pad side;
    flat: square end with rounded corners and a flat pad. Each ends exactly at Y' = tip, and
    its sides are rounded like the phalanx section (`section_prism`).
    """
    w, t = design.finger_width, design.finger_thickness
    end = L.joint_offsets(design)["tip"]
    hw, ht = 0.5 * w, 0.5 * t
    r = L.tip_length(design)
    if design.fingertip == "rounded":
        dome = Manifold.sphere(1.0, segments).rotate((-90.0, 0.0, 0.0)).scale((hw, r, ht))
        dome = dome.translate((0.0, end - r, 0.0))
        # The dome's base ellipse lies inside the rounded section, so the hull keeps it.
        slab = section_prism(design, end - r - 1.0, end - r, segments)
        return Manifold.batch_hull([dome, slab]), r + 1.0
    sides = section_prism(design, end - r - 1.0, end + 1.0, segments)
    if design.fingertip == "wedge":
        pts = [(x, end - r, z) for x in (-hw, hw) for z in (-ht, ht)]
        pts += [(x, end, z) for x in (-hw, hw) for z in (ht - L.WEDGE_EDGE, ht)]
        return hull_points(pts) ^ sides, r
    rods = [bore_x(end - r, z, -hw, hw, r, segments) for z in (ht - r, -ht + r)]
    slab = box(-hw, hw, end - r - 1.0, end - r, -ht, ht)
    return Manifold.batch_hull([*rods, slab]) ^ sides, r + 1.0


def envelope(design: HandDesign, segments: int = 32) -> Manifold:
    """The finger's outer solid before the creases and tendon bores are cut: plug, MCP neck,
    phalanges and tip, in the finger frame [mm]. It contains `finger`."""
    check_segments(segments)
    hw, ht = 0.5 * design.finger_width, 0.5 * design.finger_thickness
    g = 0.5 * L.MCP_GAP
    off = L.joint_offsets(design)
    nw, nt = L.neck_section(design)
    plug = box(-hw, hw, -g - L.PLUG_LENGTH, -g, -ht, ht)
    neck = box(-0.5 * nw, 0.5 * nw, -g - 0.5, g + 0.5, -0.5 * nt, 0.5 * nt)
    tip, tip_len = fingertip(design, segments)
    body = section_prism(design, g, off["tip"] - tip_len + 1e-3, segments)
    return Manifold.batch_boolean([plug, neck, body, tip], _UNION)


def finger(design: HandDesign, segments: int = 32) -> Manifold:
    """The printable finger in the finger frame [mm]."""
    solid = envelope(design, segments)
    g = 0.5 * L.MCP_GAP
    off = L.joint_offsets(design)
    cuts = [crease_cut(design, off["pip"]), crease_cut(design, off["dip"])]
    r = 0.5 * L.CHANNEL_DIAMETER
    start = -g - L.PLUG_LENGTH - 1.0
    n = bore_segments(segments)
    cuts += [bore_y(ch.x, ch.z, start, ch.end, r, n) for ch in L.channels(design)]
    return solid - Manifold.batch_boolean(cuts, _UNION)


from manifold3d import OpType  # noqa: E402  (kept next to its only use)

_UNION = OpType.Add
