"""One DASH finger in its own frame: plug, MCP neck, three phalanges, creases, tendon bores, tip.

All four fingers (thumb included) print from this one part. Frame and dimensions come from
`studio.geometry.dimensions`: origin at the MCP centre, +Y' toward the tip, +Z' toward the pad.
"""

from __future__ import annotations

from manifold3d import Manifold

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

__all__ = ["crease_cut", "finger", "fingertip"]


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
    flat: square end with rounded corners and a flat pad. Each ends exactly at Y' = tip.
    """
    w, t = design.finger_width, design.finger_thickness
    end = L.joint_offsets(design)["tip"]
    hw, ht = 0.5 * w, 0.5 * t
    r = L.tip_length(design)
    if design.fingertip == "rounded":
        dome = Manifold.sphere(1.0, segments).rotate((-90.0, 0.0, 0.0)).scale((hw, r, ht))
        dome = dome.translate((0.0, end - r, 0.0))
        slab = box(-hw, hw, end - r - 1.0, end - r, -ht, ht)
        return Manifold.batch_hull([dome, slab]), r + 1.0
    if design.fingertip == "wedge":
        pts = [(x, end - r, z) for x in (-hw, hw) for z in (-ht, ht)]
        pts += [(x, end, z) for x in (-hw, hw) for z in (ht - L.WEDGE_EDGE, ht)]
        return hull_points(pts), r
    rods = [bore_x(end - r, z, -hw, hw, r, segments) for z in (ht - r, -ht + r)]
    slab = box(-hw, hw, end - r - 1.0, end - r, -ht, ht)
    return Manifold.batch_hull([*rods, slab]), r + 1.0


def finger(design: HandDesign, segments: int = 32) -> Manifold:
    """The printable finger in the finger frame [mm]."""
    check_segments(segments)
    w, t = design.finger_width, design.finger_thickness
    hw, ht = 0.5 * w, 0.5 * t
    g = 0.5 * L.MCP_GAP
    off = L.joint_offsets(design)
    nw, nt = L.neck_section(design)

    plug = box(-hw, hw, -g - L.PLUG_LENGTH, -g, -ht, ht)
    neck = box(-0.5 * nw, 0.5 * nw, -g - 0.5, g + 0.5, -0.5 * nt, 0.5 * nt)
    tip, tip_len = fingertip(design, segments)
    body = box(-hw, hw, g, off["tip"] - tip_len + 1e-3, -ht, ht)
    solid = Manifold.batch_boolean([plug, neck, body, tip], _UNION)

    cuts = [crease_cut(design, off["pip"]), crease_cut(design, off["dip"])]
    r = 0.5 * L.CHANNEL_DIAMETER
    start = -g - L.PLUG_LENGTH - 1.0
    n = bore_segments(segments)
    cuts += [bore_y(ch.x, ch.z, start, ch.end, r, n) for ch in L.channels(design)]
    return solid - Manifold.batch_boolean(cuts, _UNION)


from manifold3d import OpType  # noqa: E402  (kept next to its only use)

_UNION = OpType.Add
