"""The MuJoCo hand model in Menagerie's style: compile, simulate with noisy controls, no
warnings; kinematics read back from the compiled model match the design and the CAD."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from studio.design import FINGERS, PRESETS, HandDesign
from studio.errors import SimError
from studio.geometry import dimensions as L
from studio.model.hand import (
    FINGER_JOINTS,
    HOME,
    MOUNT_JOINTS,
    PALM_DOWN,
    actuator_names,
    hand_spec,
)
from studio.model.mjcf import write_mjcf
from studio.model.objects import INSTANCES, get_instance
from studio.model.scene import scene_spec

RNG = np.random.default_rng(20240607)
RANDOM = [HandDesign.from_normalized(RNG.random(19), fingertip=tip, name=f"random{k}")
          for k, tip in zip(range(54), ["flat", "rounded", "wedge"] * 18, strict=True)]
DESIGNS = list(PRESETS.values()) + RANDOM
MM = 1e-3


def _simulate(model: mujoco.MjModel, seconds: float, rng: np.random.Generator) -> mujoco.MjData:
    """Menagerie's model test: noisy controls within ctrlrange, redrawn every 0.1 s."""
    data = mujoco.MjData(model)
    lo, hi = model.actuator_ctrlrange.T
    every = max(1, int(round(0.1 / model.opt.timestep)))
    for k in range(int(round(seconds / model.opt.timestep))):
        if k % every == 0:
            data.ctrl[:] = lo + (hi - lo) * rng.random(model.nu)
        mujoco.mj_step(model, data)
    return data


@pytest.mark.parametrize("design", DESIGNS, ids=[d.name for d in DESIGNS])
def test_compiles_and_simulates_without_warnings(design: HandDesign) -> None:
    rng = np.random.default_rng(abs(hash(design.name)) % 2**32)
    actuation = "tendon" if design.name.endswith(("3", "7")) else "joint"
    inst = INSTANCES[int(rng.integers(len(INSTANCES)))]
    model = scene_spec(design, inst, actuation).compile()
    data = _simulate(model, 1.0, rng)
    warned = {mujoco.mjtWarning(i).name: w.number for i, w in enumerate(data.warning)
              if w.number}
    assert not warned, f"{design.name}: MuJoCo warnings {warned}"
    assert np.all(np.isfinite(data.qpos))


def test_joints_actuators_and_classes() -> None:
    model = hand_spec(PRESETS["v5"]).compile()
    hinge = mujoco.mjtJoint.mjJNT_HINGE
    finger_joints = [f"{f}_{k}" for f in FINGERS for k in FINGER_JOINTS]
    assert [model.joint(n).type for n in finger_joints] == [hinge] * 16
    assert model.njnt == 16 + len(MOUNT_JOINTS)
    assert actuator_names("joint") == tuple(model.actuator(i).name for i in range(model.nu))
    for n in finger_joints:
        kind = n.split("_")[1]
        lo, hi = np.radians(L.JOINT_RANGES[kind])
        assert model.joint(n).range == pytest.approx([lo, hi])
        assert model.actuator(f"{n}_act").ctrlrange == pytest.approx([lo, hi])
    tendon = hand_spec(PRESETS["v5"], "tendon").compile()
    assert tendon.nu == 6 + 12 and tendon.ntendon == 4
    assert actuator_names("tendon") == tuple(tendon.actuator(i).name for i in range(tendon.nu))
    for g in range(model.ngeom):
        if model.geom_group[g] == 2:
            assert model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0
        else:
            assert model.geom_group[g] == 3 and model.geom_contype[g] == 1
    with pytest.raises(SimError, match="allowed: joint, tendon"):
        hand_spec(PRESETS["v5"], "muscle")  # type: ignore[arg-type]


def test_tendon_couples_pip_and_dip() -> None:
    model = hand_spec(PRESETS["v5"], "tendon").compile()
    data = mujoco.MjData(model)
    data.ctrl[model.actuator("index_pipdip_act").id] = 1.2
    for _ in range(500):
        mujoco.mj_step(model, data)
    pip, dip = data.joint("index_pip").qpos[0], data.joint("index_dip").qpos[0]
    assert pip + dip == pytest.approx(1.2, abs=0.06)
    assert pip == pytest.approx(dip, abs=0.05)  # equal crease stiffness shares it evenly


@pytest.mark.parametrize("design", DESIGNS, ids=[d.name for d in DESIGNS])
def test_link_lengths_and_finger_frames_match_design(design: HandDesign) -> None:
    model = hand_spec(design, mount=False).compile()
    for f in FINGERS:
        frame = L.finger_frame(design, f)
        assert model.body(f"{f}_proximal").pos / MM == pytest.approx(frame.origin, abs=0.1)
        assert np.linalg.norm(model.body(f"{f}_middle").pos) / MM == pytest.approx(
            design.proximal_length, abs=0.1)
        assert np.linalg.norm(model.body(f"{f}_distal").pos) / MM == pytest.approx(
            design.middle_length, abs=0.1)
        assert model.site(f"{f}_tip").pos[1] / MM == pytest.approx(design.distal_length,
                                                                   abs=0.1)


@pytest.mark.parametrize("design", DESIGNS[:16], ids=[d.name for d in DESIGNS[:16]])
def test_fingertips_at_zero_pose_agree_with_cad(design: HandDesign) -> None:
    from studio.geometry.parts import build_parts

    model = hand_spec(design, mount=False).compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    parts = build_parts(design, 16, with_housing=False)
    for f in FINGERS:
        frame = L.finger_frame(design, f)
        site = data.site(f"{f}_tip").xpos / MM
        verts = np.asarray(parts[f].to_mesh().vert_properties)[:, :3]
        axis = frame.rotation[:, 1]
        assert site @ axis == pytest.approx((verts @ axis).max(), abs=1.0)
        assert site == pytest.approx(frame.to_palm(L.tip_point(design)), abs=1.0)


def test_mount_home_pose_is_palm_down_over_the_table() -> None:
    model = scene_spec(PRESETS["v5"]).compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert data.site("palm_center").xpos == pytest.approx(HOME, abs=1e-9)
    assert data.body("palm").xmat.reshape(3, 3) == pytest.approx(PALM_DOWN, abs=1e-9)
    tips = np.array([data.site(f"{f}_tip").xpos for f in FINGERS])
    assert np.all(tips[:, 2] > 0.05)  # everything above the table top z = 0


def test_write_mjcf_loads_with_plain_mujoco(tmp_path) -> None:
    design, inst = PRESETS["v3"], get_instance("ring", 1.25)
    hand, scene = write_mjcf(design, tmp_path, "tendon", inst)
    assert (hand.name, scene.name) == ("hand.xml", "scene.xml")
    alone = mujoco.MjModel.from_xml_path(str(hand))
    loaded = mujoco.MjModel.from_xml_path(str(scene))
    built = scene_spec(design, inst, "tendon").compile()
    assert alone.nu == loaded.nu == built.nu == 18
    names = [loaded.body(i).name for i in range(loaded.nbody)]
    assert names == [built.body(i).name for i in range(built.nbody)]
    assert loaded.body_mass == pytest.approx(built.body_mass, rel=1e-5)  # 6-digit XML
    assert loaded.geom_size == pytest.approx(built.geom_size, abs=1e-7)


# ---- collision shapes against the CAD, by cross-sections ----------------------------------
def _outer_contour(solid, at: float) -> np.ndarray:
    """Outer contour (N, 2) of the section of `solid` by the plane y = at, as (x, -z)."""
    polys = solid.rotate((90.0, 0.0, 0.0)).slice(at).to_polygons()  # Rx(90): y -> z, z -> -y

    def area(p: np.ndarray) -> float:
        x, y = p[:, 0], p[:, 1]
        return 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))

    return max((np.asarray(p, dtype=float) for p in polys), key=area)


def _to_outline(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance of each point (N, 2) to the closed polyline `poly` (M, 2) [mm]."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a  # (M, 2)
    t = np.clip(((points[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    near = a + t[..., None] * ab  # (N, M, 2)
    return np.linalg.norm(points[:, None, :] - near, axis=-1).min(axis=1)


def _dense(poly: np.ndarray, step: float = 0.05) -> np.ndarray:
    out = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.append(a + (b - a) * np.linspace(0.0, 1.0, n, endpoint=False)[:, None])
    return np.vstack(out)


def _hausdorff(poly: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Two-sided Hausdorff distance between a closed polygon and a rectangle's outline [mm]."""
    rect = np.array([lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]])
    return float(max(_to_outline(_dense(poly), rect).max(),
                     _to_outline(_dense(rect), poly).max()))


SECTION_DESIGNS = list(PRESETS.values()) + RANDOM[:9]


@pytest.mark.parametrize("design", SECTION_DESIGNS, ids=[d.name for d in SECTION_DESIGNS])
def test_phalanx_collision_boxes_follow_the_rounded_cad_within_1mm(design: HandDesign) -> None:
    from studio.geometry.finger import finger

    model = hand_spec(design, mount=False).compile()
    solid = finger(design)  # finger frame: Y' along the finger, Z' toward the pad
    off = L.joint_offsets(design)
    body_y = {"proximal": 0.0, "middle": off["pip"], "distal": off["dip"]}
    corner = (np.sqrt(2.0) - 1.0) * L.PHALANX_EDGE_RADIUS  # box corner to the rounded edge
    for link, y0 in body_y.items():
        geom = model.geom(f"index_{link}")
        centre, half = geom.pos / MM, geom.size / MM
        assert geom.quat == pytest.approx([1.0, 0.0, 0.0, 0.0])
        at = y0 + centre[1]  # the middle of the box along the finger
        lo = np.array([centre[0] - half[0], -(centre[2] + half[2])])
        hi = np.array([centre[0] + half[0], -(centre[2] - half[2])])
        dist = _hausdorff(_outer_contour(solid, at), lo, hi)
        assert dist <= 1.0, (link, dist)
        assert dist == pytest.approx(corner, abs=0.01), link  # the CAD section is rounded


@pytest.mark.parametrize("preset", ["v5", "v6"])
def test_palm_plate_collision_box_follows_the_cad_within_1mm(preset: str) -> None:
    from studio.geometry.palm import plate

    design = PRESETS[preset]
    model = hand_spec(design, mount=False).compile()
    geom = model.geom("palm_plate")
    centre, half = geom.pos / MM, geom.size / MM
    solid = plate(design)
    corner = (np.sqrt(2.0) - 1.0) * L.PALM_EDGE_RADIUS  # only the palm face's edge is rounded
    # across the plate at mid height (section in x, -z) and along it at mid width (y, -z)
    across = _outer_contour(solid, centre[1])
    dist = _hausdorff(across, np.array([centre[0] - half[0], -(centre[2] + half[2])]),
                      np.array([centre[0] + half[0], -(centre[2] - half[2])]))
    assert dist == pytest.approx(corner, abs=0.01) and dist <= 1.0
    along = _outer_contour(solid.rotate((0.0, 0.0, -90.0)), -centre[0])  # x -> -y, y -> x
    dist = _hausdorff(along, np.array([centre[1] - half[1], -(centre[2] + half[2])]),
                      np.array([centre[1] + half[1], -(centre[2] - half[2])]))
    assert dist == pytest.approx(corner, abs=0.01) and dist <= 1.0
