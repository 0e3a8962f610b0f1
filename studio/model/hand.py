"""MuJoCo model of a DASH hand on its positioned mount, built with MjSpec from `layout` [m].

Conventions (Menagerie style):
- Units: metres, radians, kilograms. `layout` is in mm; every length is scaled by `MM`.
- Body `palm` carries the palm frame of `layout` (origin at the middle of the wrist edge,
  +y toward the fingers, +z out of the palm face). Per finger f in index, middle, ring,
  thumb: bodies `f_proximal`, `f_middle`, `f_distal`, each in the finger frame of `layout`
  (+Y' along the finger, +Z' toward the pad); hinge joints `f_abd` (about Z' at the MCP),
  `f_mcp`, `f_pip`, `f_dip` (about X'; positive flexes toward +Z', the pad side).
- Default classes (`hand_classes`): `dash` (root), `visual` (group 2, no contact),
  `collision` (group 3), `pad` (the phalanges: compliant contact), one class per joint kind
  (`abd`, `mcp`, `pip`, `dip`, `pipdip`, `mount_slide`, `mount_hinge`) carrying the joint
  range and the actuator ctrlrange, gains and force limit.
- Actuators, mount first: `mount_x_act, mount_y_act, mount_z_act, mount_yaw_act,
  mount_pitch_act, mount_roll_act` (targets in metres and radians relative to the home
  pose), then per finger `f_abd_act, f_mcp_act, f_pip_act, f_dip_act` (`joint` mode, 16
  position servos) or `f_abd_act, f_mcp_act, f_pipdip_act` (`tendon` mode,
  12 actuators as on the real hand; `f_pipdip_act` drives the fixed tendon `f_pipdip` =
  q_pip + q_dip and the crease stiffness shares its flexion between PIP and DIP).
- Sites: `f_tip` at `layout.tip_point` in the distal link, `palm_center` at the centre of the
  palm face.
- Mount (the arm, `mount=True`): body `mount` at `HOME` (palm centre 0.2 m above the table
  top z = 0), slides `mount_x/y/z` along world axes, then hinges `mount_yaw` (about world z),
  `mount_pitch` (about the yawed y), `mount_roll` (about the hand's forward axis), all through
  the palm centre: R = Rz(yaw) Ry(pitch) Rx(roll). At zero the palm faces down: palm +z is
  world -z, palm +y (toward the fingers) is world +x, palm +x (index side) is world +y. The
  hand is gravity compensated (the arm holds it, the servos hold the fingers).
"""

from __future__ import annotations

import mujoco
import numpy as np

from studio.design import FINGERS, HandDesign
from studio.geometry import dimensions as L
from studio.model.actuation import ACTUATIONS, Actuation, check_actuation
from studio.model.classes import (
    DRIVES,
    MOUNT_MASS,
    PAD_SOLIMP,
    PAD_SOLREF,
    Drive,
    add_defaults,
)

__all__ = [
    "ACTUATIONS",
    "DRIVES",
    "FINGER_JOINTS",
    "HOME",
    "LINKS",
    "MM",
    "MOUNT_JOINTS",
    "PALM_DOWN",
    "PAD_SOLIMP",
    "PAD_SOLREF",
    "TIMESTEP",
    "Actuation",
    "Drive",
    "actuator_names",
    "check_actuation",
    "hand_spec",
]

MM = 1e-3
"""Metres per millimetre: `layout` is in mm, the model in m."""
FINGER_JOINTS: tuple[str, ...] = ("abd", "mcp", "pip", "dip")
LINKS: tuple[str, ...] = ("proximal", "middle", "distal")
MOUNT_JOINTS: tuple[str, ...] = ("mount_x", "mount_y", "mount_z",
                                 "mount_yaw", "mount_pitch", "mount_roll")
"""Mount joints in chain (and qpos, and actuator) order: R = Rz(yaw) Ry(pitch) Rx(roll)."""
HOME = (0.0, 0.0, 0.2)
"""World position of the palm centre at the mount's zero pose [m] (table top at z = 0)."""
PALM_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""Palm frame -> world rotation at the mount's zero pose (columns: palm x, y, z in world)."""
_BOX = mujoco.mjtGeom.mjGEOM_BOX
_CAPSULE = mujoco.mjtGeom.mjGEOM_CAPSULE
_ELLIPSOID = mujoco.mjtGeom.mjGEOM_ELLIPSOID
_MESH = mujoco.mjtGeom.mjGEOM_MESH
_CYLINDER = mujoco.mjtGeom.mjGEOM_CYLINDER


def actuator_names(actuation: Actuation = "joint", mount: bool = True) -> tuple[str, ...]:
    """Actuator names in control order: the mount's six, then the fingers'."""
    check_actuation(actuation)
    kinds = FINGER_JOINTS if actuation == "joint" else ("abd", "mcp", "pipdip")
    hand = tuple(f"{f}_{k}_act" for f in FINGERS for k in kinds)
    return (tuple(f"{j}_act" for j in MOUNT_JOINTS) if mount else ()) + hand


def _quat(rot: np.ndarray) -> list[float]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, dtype=float).ravel())
    return q.tolist()


def _box(body: mujoco.MjsBody, lo: np.ndarray, hi: np.ndarray, cls: mujoco.MjsDefault,
         name: str = "", rot: np.ndarray | None = None, origin: np.ndarray | None = None,
         ) -> None:
    """Axis-aligned box [lo, hi] (mm) in a frame given by (rot, origin) in the body [mm]."""
    centre = 0.5 * (np.asarray(lo) + np.asarray(hi))
    half = 0.5 * (np.asarray(hi) - np.asarray(lo))
    pos, quat = centre, [1.0, 0.0, 0.0, 0.0]
    if rot is not None and origin is not None:
        pos, quat = rot @ centre + origin, _quat(rot)
    body.add_geom(default=cls, name=name, type=_BOX, size=(half * MM).tolist(),
                  pos=(pos * MM).tolist(), quat=quat)


def _palm(spec: mujoco.MjSpec, palm: mujoco.MjsBody, design: HandDesign) -> None:
    """Palm plate and finger mounts (the CAD's blocks of `palm.py`), collision and visual."""
    col, vis = spec.find_default("collision"), spec.find_default("visual")
    hw, h, tp = 0.5 * design.palm_width, design.palm_height, L.PALM_THICKNESS
    for cls, name in ((col, "palm_plate"), (vis, "")):
        _box(palm, np.array([-hw, 0.0, -tp]), np.array([hw, h, 0.0]), cls, name)
    for f in FINGERS:
        frame = L.finger_frame(design, f)
        lo, hi = L.mount_block(design, f)
        for cls, name in ((col, f"{f}_mount"), (vis, "")):
            _box(palm, lo, hi, cls, name, frame.rotation, frame.origin)
    palm.add_site(name="palm_center", pos=[0.0, 0.5 * h * MM, 0.0], size=[0.003, 0, 0],
                  rgba=[1.0, 0.3, 0.3, 1.0], group=4)


def _tip_mesh(spec: mujoco.MjSpec, design: HandDesign) -> str:
    """Convex mesh of the wedge tip in the distal frame: full section -> thin pad-side edge."""
    hw, ht = 0.5 * design.finger_width, 0.5 * design.finger_thickness
    d, n = design.distal_length, L.tip_length(design)
    pts = [(x, d - n, z) for x in (-hw, hw) for z in (-ht, ht)]
    pts += [(x, d, z) for x in (-hw, hw) for z in (ht - L.WEDGE_EDGE, ht)]
    spec.add_mesh(name="wedge_tip", uservert=(np.array(pts) * MM).ravel().tolist())
    return "wedge_tip"


def _distal_geoms(spec: mujoco.MjSpec, body: mujoco.MjsBody, design: HandDesign,
                  finger: str) -> None:
    """The distal phalanx with the fingertip the CAD has (`layout.tip_length`)."""
    hw, ht = 0.5 * design.finger_width, 0.5 * design.finger_thickness
    d, n, start = design.distal_length, L.tip_length(design), 0.5 * L.CREASE_GAP
    for cls_name in ("pad", "visual_pad"):
        cls = spec.find_default(cls_name)
        col = cls_name == "pad"
        _box(body, np.array([-hw, start, -ht]), np.array([hw, d - n, ht]), cls,
             f"{finger}_distal" if col else "")
        tip = f"{finger}_tip" if col else ""
        if design.fingertip == "rounded":
            body.add_geom(default=cls, name=tip, type=_ELLIPSOID,
                          size=[hw * MM, n * MM, ht * MM], pos=[0.0, (d - n) * MM, 0.0])
        elif design.fingertip == "wedge":
            body.add_geom(default=cls, name=tip, type=_MESH, meshname="wedge_tip")
        else:
            # Square end, pad and back edges rounded with radius n (capsules along X').
            _box(body, np.array([-hw, d - n, -(ht - n)]), np.array([hw, d, ht - n]), cls, tip)
            for k, z in enumerate((ht - n, -(ht - n))):
                body.add_geom(default=cls, name=f"{finger}_tip_edge{k}" if col else "",
                              type=_CAPSULE, size=[n * MM, 0.0, 0.0],
                              fromto=[(-hw + n) * MM, (d - n) * MM, z * MM,
                                      (hw - n) * MM, (d - n) * MM, z * MM])


def _finger(spec: mujoco.MjSpec, palm: mujoco.MjsBody, design: HandDesign, f: str) -> None:
    frame = L.finger_frame(design, f)
    off = L.joint_offsets(design)
    hw, ht = 0.5 * design.finger_width, 0.5 * design.finger_thickness
    g, cg = 0.5 * L.MCP_GAP, 0.5 * L.CREASE_GAP
    pad, vis = spec.find_default("pad"), spec.find_default("visual")
    prox = palm.add_body(name=f"{f}_proximal", pos=(frame.origin * MM).tolist(),
                         quat=_quat(frame.rotation), gravcomp=1.0)
    prox.add_joint(default=spec.find_default("abd"), name=f"{f}_abd", axis=[0, 0, 1])
    prox.add_joint(default=spec.find_default("mcp"), name=f"{f}_mcp", axis=[1, 0, 0])
    lengths = {"proximal": (g, off["pip"] - cg), "middle": (cg, design.middle_length - cg)}
    for cls, name in ((pad, f"{f}_proximal"), (vis, "")):
        _box(prox, np.array([-hw, lengths["proximal"][0], -ht]),
             np.array([hw, lengths["proximal"][1], ht]), cls, name)
    nw, nt = L.neck_section(design)
    _box(prox, np.array([-0.5 * nw, -g, -0.5 * nt]), np.array([0.5 * nw, g, 0.5 * nt]), vis)
    mid = prox.add_body(name=f"{f}_middle", pos=[0.0, off["pip"] * MM, 0.0], gravcomp=1.0)
    mid.add_joint(default=spec.find_default("pip"), name=f"{f}_pip", axis=[1, 0, 0])
    for cls, name in ((pad, f"{f}_middle"), (vis, "")):
        _box(mid, np.array([-hw, lengths["middle"][0], -ht]),
             np.array([hw, lengths["middle"][1], ht]), cls, name)
    dist = mid.add_body(name=f"{f}_distal", pos=[0.0, design.middle_length * MM, 0.0],
                        gravcomp=1.0)
    dist.add_joint(default=spec.find_default("dip"), name=f"{f}_dip", axis=[1, 0, 0])
    _distal_geoms(spec, dist, design, f)
    tip = L.tip_point(design) - np.array([0.0, off["dip"], 0.0])
    dist.add_site(name=f"{f}_tip", pos=(tip * MM).tolist(), size=[0.002, 0, 0],
                  rgba=[1.0, 0.3, 0.3, 1.0], group=4)
    spec.add_exclude(bodyname1="palm", bodyname2=f"{f}_proximal")


TIMESTEP = 0.004
"""Physics step [s], 10 substeps per 40 ms control step. The presets and random designs stay
warning-free under noisy controls; 2 ms gave the same scripted metric within 0.2 points at
1.6x the cost. 8 ms was tried for training throughput (1.55x faster stepping, warning-free)
and rejected: v7's board x1 grasp went from 100 % to 6 % (docs/benchmarks.md, "Training
throughput and the physics step"). Part of the metric: changing it bumps
`studio.task.definition.METRIC_REVISION`."""


def _actuators(spec: mujoco.MjSpec, actuation: Actuation, mount: bool) -> None:
    joint, tendon = mujoco.mjtTrn.mjTRN_JOINT, mujoco.mjtTrn.mjTRN_TENDON
    if mount:
        for j in MOUNT_JOINTS:
            kind = "mount_slide" if j in ("mount_x", "mount_y", "mount_z") else "mount_hinge"
            spec.add_actuator(default=spec.find_default(kind), name=f"{j}_act", target=j,
                              trntype=joint)
    for f in FINGERS:
        for k in ("abd", "mcp"):
            spec.add_actuator(default=spec.find_default(k), name=f"{f}_{k}_act",
                              target=f"{f}_{k}", trntype=joint)
        if actuation == "joint":
            for k in ("pip", "dip"):
                spec.add_actuator(default=spec.find_default(k), name=f"{f}_{k}_act",
                                  target=f"{f}_{k}", trntype=joint)
        else:
            ten = spec.add_tendon(name=f"{f}_pipdip")
            ten.wrap_joint(f"{f}_pip", 1.0)
            ten.wrap_joint(f"{f}_dip", 1.0)
            spec.add_actuator(default=spec.find_default("pipdip"), name=f"{f}_pipdip_act",
                              target=f"{f}_pipdip", trntype=tendon)


def hand_spec(design: HandDesign, actuation: Actuation = "joint", *,
              mount: bool = True) -> mujoco.MjSpec:
    """The hand of `design` as an MjSpec: on its 6-DoF mount at `HOME`, or (`mount=False`)
    fixed with the palm frame at the world origin."""
    check_actuation(actuation)
    spec = mujoco.MjSpec()
    spec.modelname = f"dash_{design.name}"
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    add_defaults(spec, actuation, design)
    if design.fingertip == "wedge":
        _tip_mesh(spec, design)
    parent = spec.worldbody
    palm_pos, palm_quat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    if mount:
        parent = spec.worldbody.add_body(name="mount", pos=list(HOME), childclass="dash",
                                         gravcomp=1.0)
        # The arm's wrist flange above the palm's back (visual; it carries the mount's mass).
        parent.add_geom(default=spec.find_default("visual"), type=_CYLINDER,
                        size=[0.03, 0.01, 0.0], pos=[0.0, 0.0, 0.05], mass=MOUNT_MASS,
                        rgba=[0.5, 0.5, 0.55, 1.0])
        axes = np.eye(3).tolist() + np.eye(3)[::-1].tolist()  # x y z, then z y x
        for j, axis in zip(MOUNT_JOINTS, axes, strict=True):
            kind = "mount_slide" if j in ("mount_x", "mount_y", "mount_z") else "mount_hinge"
            jtype = mujoco.mjtJoint.mjJNT_SLIDE if kind == "mount_slide" else \
                mujoco.mjtJoint.mjJNT_HINGE
            parent.add_joint(default=spec.find_default(kind), name=j, type=jtype, axis=axis)
        centre = np.array([0.0, 0.5 * design.palm_height * MM, 0.0])
        palm_pos, palm_quat = (-PALM_DOWN @ centre).tolist(), _quat(PALM_DOWN)
    palm = parent.add_body(name="palm", pos=palm_pos, quat=palm_quat, childclass="dash",
                           gravcomp=1.0)
    _palm(spec, palm, design)
    for f in FINGERS:
        _finger(spec, palm, design, f)
    _actuators(spec, actuation, mount)
    return spec
