"""CAD invariants measured on the meshes: one watertight solid per part, exact dimensions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from manifold3d import Error

from studio.design import FINGERS, PRESETS, SEARCH_NAMES, HandDesign
from studio.geometry import dimensions as L
from studio.geometry.mesh import to_trimesh
from studio.geometry.parts import PART_NAMES, build_parts, print_parts
from studio.geometry.report import crease_walls

D = len(SEARCH_NAMES)


def assert_printable(parts):
    assert set(parts) == set(PART_NAMES)
    for name, solid in parts.items():
        assert solid.status() == Error.NoError, name
        assert len(solid.decompose()) == 1, f"{name} is not one solid"
        mesh = to_trimesh(solid)
        assert mesh.is_watertight, name
        assert mesh.is_winding_consistent, name
        assert mesh.volume == pytest.approx(solid.volume(), rel=1e-6), name
        assert solid.volume() > 0


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_presets_are_printable(preset):
    parts = build_parts(PRESETS[preset])
    assert_printable(parts)
    # Topology: a finger has 6 through-holes (tendon bores crossing the neck and creases),
    # the palm one per tendon bore (16) and one per housing screw (4).
    for f in FINGERS:
        assert parts[f].genus() == 6
    assert parts["palm"].genus() == 20


@pytest.mark.parametrize("corner", ["min", "max", "alternate", "alternate_inv"])
def test_named_corners_are_printable(corner):
    bits = {"min": np.zeros(D), "max": np.ones(D), "alternate": np.arange(D) % 2,
            "alternate_inv": 1 - np.arange(D) % 2}[corner]
    for tip in ("rounded", "wedge", "flat"):
        assert_printable(build_parts(HandDesign.from_normalized(bits, fingertip=tip)))


def _settings(n: int) -> settings:
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])


@_settings(300)
@given(unit=st.lists(st.floats(0.0, 1.0), min_size=D, max_size=D),
       tip=st.sampled_from(["rounded", "wedge", "flat"]))
def test_random_designs_are_printable(unit, tip):
    assert_printable(build_parts(HandDesign.from_normalized(unit, fingertip=tip)))


@_settings(100)
@given(bits=st.lists(st.booleans(), min_size=D, max_size=D),
       tip=st.sampled_from(["rounded", "wedge", "flat"]))
def test_box_corners_are_printable(bits, tip):
    assert_printable(build_parts(HandDesign.from_normalized(np.array(bits, float), fingertip=tip)))


# ---- dimensions, measured on the mesh ---------------------------------------------------


def _back_face(mesh: trimesh.Trimesh):
    """Normal and area centroid of the plug's back face, found on the mesh alone.

    The rough long axis (principal axis of the vertices) picks the planar facets facing
    along it; the largest is the back face (W x T less four bores; the plug's step faces lose
    the neck's section, a flat tip's end face its rounded corners). Its exact normal is -Y'.
    """
    centred = mesh.vertices - mesh.vertices.mean(0)
    rough = np.linalg.svd(centred, full_matrices=False)[2][0]
    facing = np.abs(mesh.facets_normal @ rough) > 0.99
    best = int(np.argmax(np.where(facing, mesh.facets_area, -1.0)))
    faces = mesh.facets[best]
    normal = mesh.face_normals[faces[0]]
    # Centre of the outer rectangle: the bores are not symmetric toward the pad, so use the
    # mid-range of the face's vertices along two in-plane directions, not its area centroid.
    pts = mesh.vertices[np.unique(mesh.faces[faces])]
    u = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    centre = pts.mean(0)
    for axis in (u, v):
        proj = (pts - centre) @ axis
        centre = centre + 0.5 * (proj.max() + proj.min()) * axis
    return normal, centre


def _measure(design: HandDesign, finger: str):
    """(base x, base y, yaw deg, length along the axis) measured from the finger mesh."""
    mesh = to_trimesh(build_parts(design, with_housing=False)[finger])
    normal, centroid = _back_face(mesh)
    axis = -normal  # the back face looks back along -Y'
    base = centroid + (0.5 * L.MCP_GAP + L.PLUG_LENGTH) * axis
    length = float(np.max((mesh.vertices - base) @ axis))
    if finger != "thumb":
        yaw = math.degrees(math.atan2(-axis[0], axis[1]))
    else:
        # Slice just past the PIP apex: the section is the web at the finger's back, so its
        # centroid lies on -Z' from the axis; Z' = (-sin yaw, cos yaw, 0).
        at = base + (design.proximal_length + 0.01) * axis
        lines = trimesh.intersections.mesh_plane(mesh, axis, at)
        mids = lines.mean(1)
        w = np.linalg.norm(lines[:, 1] - lines[:, 0], axis=1)
        offset = (mids * w[:, None]).sum(0) / w.sum() - at
        z_axis = -offset / np.linalg.norm(offset)
        yaw = math.degrees(math.atan2(-z_axis[0], z_axis[1]))
    return base[0], base[1], yaw, length, axis


@pytest.mark.parametrize("preset", ["v3", "v5", "v6", "v7"])
@pytest.mark.parametrize("finger", FINGERS)
def test_finger_placement_and_length_from_mesh(preset, finger):
    d = PRESETS[preset]
    x, y, yaw, length, axis = _measure(d, finger)
    want_x, want_y, want_yaw = d.finger_base(finger)
    assert x == pytest.approx(want_x, abs=0.1)
    assert y == pytest.approx(want_y, abs=0.1)
    assert yaw == pytest.approx(want_yaw, abs=0.05)
    # Fingertip extra is 0 mm for every shape: distal_length runs to the tip's end.
    assert length == pytest.approx(d.proximal_length + d.middle_length + d.distal_length, abs=0.1)
    if finger == "thumb":
        assert axis == pytest.approx([0, 0, 1], abs=1e-6)


def test_dimensions_of_random_designs_from_mesh():
    rng = np.random.default_rng(7)
    for _ in range(6):
        d = HandDesign.from_normalized(rng.random(D), fingertip=str(rng.choice(
            ["rounded", "wedge", "flat"])))
        for finger in ("index", "ring", "thumb"):
            x, y, yaw, length, _ = _measure(d, finger)
            bx, by, byaw = d.finger_base(finger)
            assert (x, y) == pytest.approx((bx, by), abs=0.1)
            assert yaw == pytest.approx(byaw, abs=0.05)
            assert length == pytest.approx(
                d.proximal_length + d.middle_length + d.distal_length, abs=0.1)


@pytest.mark.parametrize("preset", ["v5", "v6"])
def test_palm_extents_from_mesh(preset):
    d = PRESETS[preset]
    mesh = to_trimesh(build_parts(d, with_housing=False)["palm"])
    back = mesh.vertices[np.abs(mesh.vertices[:, 2] + L.PALM_THICKNESS) < 1e-6]
    assert back[:, 0].min() == pytest.approx(-d.palm_width / 2, abs=1e-3)
    assert back[:, 0].max() == pytest.approx(d.palm_width / 2, abs=1e-3)
    assert back[:, 1].min() == pytest.approx(0.0, abs=1e-3)
    assert back[:, 1].max() == pytest.approx(d.palm_height, abs=1e-3)


def test_off_plate_mounts_are_bridged():
    # v6: finger bases at y = 84 on a 74 mm palm; the palm still is one solid reaching them.
    d = PRESETS["v6"]
    palm = build_parts(d, with_housing=False)["palm"]
    assert len(palm.decompose()) == 1
    assert palm.bounding_box()[4] == pytest.approx(84 - 0.5 * L.MCP_GAP, abs=1e-6)


def test_crease_walls_measured_by_slicing():
    d = PRESETS["v5"]  # 19 x 16 mm section
    walls = crease_walls(d)
    assert walls["pip"] == pytest.approx(0.2 * 16, abs=1e-6)  # web = 20% of 16 mm
    assert walls["dip"] == pytest.approx(3.2, abs=1e-6)
    assert walls["mcp"] == pytest.approx(min(0.5 * 19, 0.45 * 16), abs=1e-6)


@pytest.mark.parametrize("tip", ["rounded", "wedge", "flat"])
def test_fingertip_shapes_differ_and_end_at_length(tip):
    d = HandDesign(fingertip=tip)
    parts = print_parts(d)
    f = to_trimesh(parts["index"])  # finger frame, laid on its back: pad side up
    assert f.bounds[1][1] - f.bounds[0][1] == pytest.approx(
        L.PLUG_LENGTH + 0.5 * L.MCP_GAP + 100.0, abs=1e-6)
    end = f.vertices[f.vertices[:, 1] > f.bounds[1][1] - 1e-6]
    height = end[:, 2].max() - end[:, 2].min()
    expected = {"rounded": 0.0, "wedge": 2.0, "flat": 16 - 2 * min(3.0, 4.0)}[tip]
    assert height == pytest.approx(expected, abs=1e-6)


def test_print_parts_sit_on_the_bed():
    for name, solid in print_parts(PRESETS["v7"]).items():
        assert solid.bounding_box()[2] == pytest.approx(0.0, abs=1e-9), name


# ---- the rounded look (docs/cad.md): phalanx edges and the palm face's edge --------------


@pytest.mark.parametrize("preset", ["v5", "v6"])
def test_phalanx_section_is_rounded_and_keeps_its_size(preset):
    from studio.geometry.finger import finger

    d = PRESETS[preset]
    r, w, t = L.PHALANX_EDGE_RADIUS, d.finger_width, d.finger_thickness
    upright = finger(d).rotate((90.0, 0.0, 0.0))  # Y' -> z
    for at in (0.5 * d.proximal_length, d.proximal_length + 0.5 * d.middle_length):
        section = upright.slice(at)
        x0, y0, x1, y1 = section.bounds()
        assert (x1 - x0, y1 - y0) == pytest.approx((w, t), abs=1e-6)
        outer = max(section.decompose(), key=lambda s: s.area())  # bores are holes in it
        full = abs(outer.hull().area())
        # w x t less the four corners a radius r takes off; the polygon of each quarter
        # circle (4 edges at 32 segments) takes 0.08 mm^2 more
        assert full == pytest.approx(w * t - (4.0 - math.pi) * r * r, abs=0.4)


def test_palm_face_edge_is_rounded_and_the_back_face_is_not():
    from studio.geometry.palm import plate

    d = PRESETS["v5"]
    mesh = to_trimesh(plate(d))
    hw, h, re = 0.5 * d.palm_width, d.palm_height, L.PALM_EDGE_RADIUS
    face = mesh.vertices[np.abs(mesh.vertices[:, 2]) < 1e-6]  # the palm face, z = 0
    assert face[:, 0].max() == pytest.approx(hw - re, abs=1e-6)
    assert face[:, 1].min() == pytest.approx(re, abs=1e-6)
    assert face[:, 1].max() == pytest.approx(h - re, abs=1e-6)
    back = mesh.vertices[np.abs(mesh.vertices[:, 2] + L.PALM_THICKNESS) < 1e-6]
    assert back[:, 0].max() == pytest.approx(hw, abs=1e-6)
    assert mesh.is_watertight
