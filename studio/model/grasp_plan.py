"""Grasp poses for the scripted controller, per design: candidates of three kinds.

- `scissor`: a pinch between the flat sides of two neighbouring fingers (`plan_grasp`).
- `wrap`: a palm-down power wrap, the thumb against index, middle and ring
  (`opposed_grasp`).
- `pinch`: a palm-down thumb-index-middle tripod at the fingertips (`opposed_grasp`).

`candidate_grasps` lists them for one design and instance; the scripted controller picks one
per instance by short simulated trials (`studio.policies.scripted.choose_grasps`), so the
thumb's placement decides how well a design's opposed grasps hold. docs/policies.md says
how they are chosen and what each does on rounded tips.

Scissor. With the mount pitched 90 deg (palm vertical, fingers straight down), MCP abduction of two
neighbouring fingers is a scissor motion in the palm plane: the fingers' flat sides are
vertical jaws that reach the table, and a contact at any height is a sideways squeeze. Why
a scissor rather than a thumb opposition on today's hands: docs/policies.md.

The plan, in the grasp frame (object at the origin, hand yaw 0): the chosen pair (index-
middle for narrow objects, index-ring for wide ones) straddles the object at the contact
height (`contact_height`), the idle fingers and the thumb are flexed or held out of the way,
the fingertips end `TIP_CLEARANCE` above the table. `open` sets the pair's gap to the object
width plus `OPEN_MARGIN` on each side, `closed` drives it `SQUEEZE` into the object: the
abduction servos press with kp x the angle error.

Opposed (wrap, pinch). The palm faces down (mount pitch 0); the object sits under the palm
between the thumb (standing on the palm face, pointing down) and the fingers' line of MCPs,
at a fraction `depth` of the way from the thumb's base to the fingers' (palm y), and across
the hand (palm x) midway between the thumb and the closing fingers. The hand is lowered
until its lowest point, in the open pose or with the closing fingers straight down, is
`OPPOSED_CLEARANCE` above the table, so the thumb tip and fingertips reach down beside the
object. The open pose leans the thumb back and the fingers forward; the closed targets
lie beyond contact, so the force-limited servos squeeze (docs/model.md, drives).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from studio.design import FINGERS, HandDesign
from studio.geometry import dimensions as L
from studio.model.hand import FINGER_JOINTS, MM, PALM_DOWN
from studio.model.objects import ObjectInstance

__all__ = [
    "GRASP_KINDS",
    "GraspPose",
    "candidate_grasps",
    "contact_height",
    "grasp_width",
    "opposed_grasp",
    "plan_grasp",
    "pose_candidates",
]

TIP_CLEARANCE = 0.002
"""Fingertips above the table at the grasp pose [m]."""
OPEN_MARGIN = 0.010
"""Gap between each jaw and the object before closing [m]."""
HOVER_CLEARANCE = 0.03
"""Fingertips above the object's top while the hand moves over it [m]."""
SQUEEZE = 0.010
"""How far the jaws are driven into the object in total [m]."""
PITCH = 0.5 * math.pi
"""Mount pitch of the scissor grasp: palm vertical, fingers pointing down [rad]."""
TILT = {"flat": 0.0, "wedge": 0.0, "rounded": math.radians(45.0)}
"""Fingers tilted forward from vertical by fingertip shape [rad]: a dome's sides curve in
over its last min(w, t)/2, so rounded tips lean until their flat sides reach low objects."""
GRASP_KINDS: tuple[str, ...] = ("scissor", "wrap", "pinch")
"""The grasp kinds the planner offers."""
DEPTHS: tuple[float, ...] = (0.45, 0.6)
"""Object centre between the thumb's base (0) and the fingers' MCP line (1), palm y, of the
opposed candidates [1]."""
_ABD_LIMIT = math.radians(L.JOINT_RANGES["abd"][1]) - 0.01
_IDLE = {"mcp": 0.5 * math.pi, "pip": 1.7, "dip": 1.0}  # folded, clear of its mount


@dataclass(frozen=True)
class GraspPose:
    """The scripted grasp of one design on one object instance."""

    mount: tuple[float, float, float, float]
    """Palm centre x, y relative to the object in the grasp frame [m], palm centre height
    above the table [m], mount pitch [rad]."""
    open: tuple[float, ...]
    """16 finger joint targets before closing (FINGERS x abd, mcp, pip, dip) [rad]."""
    closed: tuple[float, ...]
    """16 finger joint targets of the squeeze [rad]."""
    yaw_offset: float
    """Hand yaw minus object yaw [rad]."""
    yaw_period: float
    """Symmetry period of the hand yaw choice [rad]; 0: the hand yaw is always 0."""
    pair: tuple[str, str]
    """The two fingers that pinch: (upper jaw at larger palm x, lower jaw)."""
    hover: float
    """Palm centre height of the approach: fingertips `HOVER_CLEARANCE` above the object [m]."""
    kind: str = "scissor"
    """Grasp kind: one of `GRASP_KINDS`."""
    label: str = "scissor"
    """Names the candidate, e.g. `wrap d0.45 yaw90` (kind, depth, yaw offset in degrees)."""


def grasp_width(instance: ObjectInstance) -> float:
    """Width of the object between the jaws [m] (grasp frame y: across the pinch)."""
    d = dict(instance.dimensions)
    return {"barbell": 2 * d.get("bar_radius", 0.0), "board": d.get("width", 0.0),
            "cross3d": d.get("span", 0.0), "pen": 2 * d.get("radius", 0.0),
            "ring": d.get("outer_diameter", 0.0),
            "sphere": 2 * d.get("radius", 0.0)}[instance.name]


def contact_height(instance: ObjectInstance) -> float:
    """Height of the jaw contacts above the table: the object's widest section [m]."""
    return instance.rest_height


def _yaw_choice(instance: ObjectInstance) -> tuple[float, float]:
    """(offset, period): long objects lie along the palm normal, the board's width and the
    cross's arms across the jaws; ring and sphere need no yaw."""
    if instance.name in ("pen", "barbell", "board"):
        return 0.0, math.pi
    if instance.name == "cross3d":
        return 0.0, 0.5 * math.pi
    return 0.0, 0.0


def _abd_for(design: HandDesign, finger: str, jaw_s: float, lever: float, side: float) -> float:
    """Abduction [rad] that puts `finger`'s jaw face at palm x = jaw_s, `lever` [mm] below
    the MCP; `side` is +1 when the face looks toward +x (the finger is the lower jaw)."""
    x0, _, yaw = design.finger_base(finger)
    hw = 0.5 * design.finger_width
    # Fingers straight in the (vertical) palm plane: a point `lever` along the finger lies at
    # palm x = x0 - lever * sin(abd + yaw); positive abduction turns toward -x.
    s = (x0 + side * hw - jaw_s) / lever
    angle = math.asin(max(-1.0, min(1.0, s))) - math.radians(yaw)
    return max(-_ABD_LIMIT, min(_ABD_LIMIT, angle))


def _jaw_offset(design: HandDesign) -> float:
    """Where the jaw faces near the tip are, toward the pad from the finger's midline [mm]:
    a wedge's is its thin pad-side edge; flat and rounded tips are centred."""
    return float(L.tip_point(design)[2]) if design.fingertip == "wedge" else 0.0


def _rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _lowest(design: HandDesign, rot: np.ndarray, tip: np.ndarray) -> float:
    """World height of the finger's lowest tip point relative to the tip reference point
    `tip` (palm frame, mm) of a straight finger, for a hand rotation `rot` [mm]."""
    ht, n = 0.5 * design.finger_thickness, L.tip_length(design)
    y_dir, z_dir = rot[:, 1], rot[:, 2]  # finger Y' and Z' (palm y, z) in the world
    end = rot @ tip
    if design.fingertip == "rounded":
        centre = end - n * y_dir
        return float(centre[2] - math.hypot(n * y_dir[2], ht * z_dir[2]) - end[2])
    zs = (ht - L.WEDGE_EDGE, ht) if design.fingertip == "wedge" else (-ht, ht)
    ref = end - float(L.tip_point(design)[2]) * z_dir
    return float(min((ref + z * z_dir)[2] for z in zs) - end[2])


def plan_grasp(design: HandDesign, instance: ObjectInstance,
               pitch: float | None = None) -> GraspPose:
    """The scissor pinch of `design` on `instance` (kind `scissor`), at mount `pitch`
    [rad] (default `PITCH` less the fingertip's `TILT`; above 0, fingers pointing down)."""
    width = grasp_width(instance) / MM  # mm
    hc = contact_height(instance) / MM
    length = L.joint_offsets(design)["tip"]
    gap_im = (design.index_x - design.middle_x) - design.finger_width
    # Index-middle while the object fits with abduction to spare, else index-ring.
    reach = gap_im + 2 * (length - hc) * math.sin(math.radians(12.0))
    pair = ("index", "middle") if width + 2 * OPEN_MARGIN / MM <= reach else ("index", "ring")
    upper, lower = pair
    # Reference line: the pair's mean MCP, along palm +y, through the middle of the jaws
    # near the tip (`_jaw_offset`); the object is centred on it.
    frames = [L.finger_frame(design, f) for f in pair]
    base = np.mean([fr.origin for fr in frames], axis=0)
    base[2] += _jaw_offset(design)
    y_dir = np.array([0.0, 1.0, 0.0])
    centre = np.array([0.0, 0.5 * design.palm_height, 0.0])
    if pitch is None:
        pitch = PITCH - TILT[design.fingertip]
    elif not 0.0 < pitch <= PITCH:
        raise ValueError(f"scissor pitch {pitch!r} rad; allowed: (0, pi/2]")
    rot = _rot_y(pitch) @ PALM_DOWN
    # World offsets from the palm centre (mm): the lowest tip point TIP_CLEARANCE above the
    # table fixes the palm height; the jaw line crossing the contact height fixes the lever.
    tip = rot @ (base + length * y_dir - centre)
    palm_z = TIP_CLEARANCE / MM - (tip[2] + _lowest(design, rot, base + length * y_dir))
    at0 = rot @ (base - centre)
    lever = (hc - palm_z - at0[2]) / float((rot @ y_dir)[2])
    contact = at0 + lever * (rot @ y_dir)
    mount = (float(-contact[0] * MM), float(-contact[1] * MM), float(palm_z * MM), pitch)
    centre_s = float(base[0])

    def targets(gap: float) -> tuple[float, ...]:
        q = {f"{f}_{k}": 0.0 for f in FINGERS for k in FINGER_JOINTS}
        for f in FINGERS:
            if f not in pair and f != "thumb":
                for k, v in _IDLE.items():
                    q[f"{f}_{k}"] = v
        q[f"{upper}_abd"] = _abd_for(design, upper, centre_s + 0.5 * gap, lever, -1.0)
        q[f"{lower}_abd"] = _abd_for(design, lower, centre_s - 0.5 * gap, lever, +1.0)
        return tuple(q[f"{f}_{k}"] for f in FINGERS for k in FINGER_JOINTS)

    offset_yaw, period = _yaw_choice(instance)
    top = instance.rest_height + float(instance.extent[2])
    hover = mount[2] + top + HOVER_CLEARANCE - TIP_CLEARANCE
    return GraspPose(mount, targets(width + 2 * OPEN_MARGIN / MM),
                     targets(width - SQUEEZE / MM), offset_yaw, period, pair, hover)


# ---- thumb-opposed grasps -----------------------------------------------------------------
_OPEN = {"thumb": (-0.17, 0.0, 0.0), "finger": (1.05, 0.0, 0.0), "away": (-0.17, 0.0, 0.0)}
"""MCP, PIP, DIP [rad] before closing: the thumb leans back 10 deg, the closing fingers point
down-forward at 60 deg, fingers that stay out (the pinch's ring) lean back."""
_CLOSED = {
    "wrap": {"thumb": (1.05, 0.7, 0.35), "finger": (1.57, 1.57, 1.05)},
    "pinch": {"thumb": (0.35, 0.0, 0.0), "finger": (1.57, 0.3, 0.15)},
}
"""Closing targets [rad], beyond contact: the force limit sets the squeeze. The wrap curls
every joint; the pinch keeps the tips low (thumb MCP only, fingers barely curled), so thin
objects stay between the tips instead of being pushed out under them."""
OPPOSED_CLEARANCE = 0.0
"""Lowest hand point above the table at an opposed grasp pose [m]: the tips graze the table
(2 mm left boards and rings of 9-12 mm between the rounded tip edges: 0-2 of 6 held)."""
_CLOSING = {"wrap": ("index", "middle", "ring"), "pinch": ("index", "middle")}


def _opposed_yaws(instance: ObjectInstance) -> tuple[tuple[float, float], ...]:
    """(offset, period) choices of the hand yaw: the squeeze runs along palm y (world x at
    yaw 0). Pen and barbell across their axis (squeezed end to end, the barbell ended 4-5 cm
    apart in the palm from one run to the next), the board either way round, the cross
    along its arms."""
    if instance.name in ("pen", "barbell"):
        return ((0.5 * math.pi, math.pi),)
    if instance.name == "board":
        return (0.0, math.pi), (0.5 * math.pi, math.pi)
    if instance.name == "cross3d":
        return ((0.0, 0.5 * math.pi),)
    return ((0.0, 0.0),)


def _hand_model(design: HandDesign) -> mujoco.MjModel:
    """The fixed hand (palm frame = world) of a design, compiled once per design."""
    key = (tuple(design.parameters().items()))
    model = _HANDS.get(key)
    if model is None:
        from studio.model.hand import hand_spec

        model = hand_spec(design, mount=False).compile()
        if len(_HANDS) > 32:
            _HANDS.clear()
        _HANDS[key] = model
    return model


_HANDS: dict[tuple[object, ...], mujoco.MjModel] = {}


def _support(model: mujoco.MjModel, q: dict[str, float], down: np.ndarray) -> float:
    """Furthest extent of the hand's collision geoms along `down` (palm frame) [m]."""
    data = mujoco.MjData(model)
    for name, v in q.items():
        data.qpos[model.joint(name).qposadr[0]] = v
    mujoco.mj_kinematics(model, data)
    best = -np.inf
    G = mujoco.mjtGeom
    for g in range(model.ngeom):
        if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0:
            continue
        rot = data.geom_xmat[g].reshape(3, 3)
        local = rot.T @ down
        size = model.geom_size[g]
        kind = model.geom_type[g]
        if kind == G.mjGEOM_BOX:
            ext = float(np.abs(local) @ size)
        elif kind == G.mjGEOM_ELLIPSOID:
            ext = float(np.linalg.norm(local * size))
        elif kind == G.mjGEOM_CAPSULE:
            ext = abs(float(local[2])) * size[1] + size[0]
        elif kind == G.mjGEOM_MESH:
            adr, n = model.mesh_vertadr[model.geom_dataid[g]], \
                model.mesh_vertnum[model.geom_dataid[g]]
            ext = float(np.max(model.mesh_vert[adr:adr + n] @ local))
        else:
            ext = float(model.geom_rbound[g])
        best = max(best, float(data.geom_xpos[g] @ down) + ext)
    return best


def _joints(design: HandDesign, targets: dict[str, tuple[float, float, float]]) -> dict[str, float]:
    q: dict[str, float] = {}
    for f in FINGERS:
        mcp, pip, dip = targets[f]
        q.update({f"{f}_abd": 0.0, f"{f}_mcp": mcp, f"{f}_pip": pip, f"{f}_dip": dip})
    return q


def _vector(q: dict[str, float]) -> tuple[float, ...]:
    return tuple(q[f"{f}_{k}"] for f in FINGERS for k in FINGER_JOINTS)


def opposed_grasp(design: HandDesign, instance: ObjectInstance, kind: str,
                  depth: float = DEPTHS[0], yaw: tuple[float, float] = (0.0, 0.0)
                  ) -> GraspPose:
    """A thumb-opposed grasp (`wrap` or `pinch`, module docstring) of `design` on `instance`.

    Args:
      design: the hand.
      instance: the object, resting at the origin.
      kind: `wrap` (thumb against index, middle and ring) or `pinch` (thumb, index, middle).
      depth: where the object sits between the thumb's base (0) and the fingers' MCPs (1).
      yaw: (offset, period) of the hand yaw relative to the object's [rad].
    """
    if kind not in _CLOSED:
        raise ValueError(f"opposed grasp kind {kind!r}; allowed: {', '.join(_CLOSED)}")
    closing = _CLOSING[kind]
    role = {f: ("thumb" if f == "thumb" else "finger" if f in closing else "away")
            for f in FINGERS}
    open_q = _joints(design, {f: _OPEN[role[f]] for f in FINGERS})
    shut = _CLOSED[kind]
    closed_q = _joints(design, {f: shut[role[f]] if role[f] != "away" else _OPEN["away"]
                                for f in FINGERS})
    straight = _joints(design, {f: (0.5 * math.pi, 0.0, 0.0) if role[f] == "finger"
                                else _OPEN[role[f]] for f in FINGERS})
    # Palm frame (mm): thumb base, the closing fingers' mean MCP.
    tx, ty, _ = design.finger_base("thumb")
    fx = float(np.mean([design.finger_base(f)[0] for f in closing]))
    fy = float(np.mean([design.finger_base(f)[1] for f in closing]))
    x_o, y_o = 0.5 * (tx + fx), ty + depth * (fy - ty)
    # Palm down (pitch 0): world down is palm +z; the palm face sits `low` above the
    # table when the hand's lowest point is OPPOSED_CLEARANCE above it.
    model = _hand_model(design)
    down = np.array([0.0, 0.0, 1.0])
    low = OPPOSED_CLEARANCE + max(_support(model, open_q, down),
                                 _support(model, straight, down))
    z_o = (low - instance.rest_height) / MM  # object centre below the palm face [mm]
    centre = np.array([0.0, 0.5 * design.palm_height, 0.0])
    rel = PALM_DOWN @ (np.array([x_o, y_o, z_o]) - centre) * MM  # palm centre -> object
    mount = (float(-rel[0]), float(-rel[1]), float(low), 0.0)
    top = instance.rest_height + float(instance.extent[2])
    hover = low + top + HOVER_CLEARANCE
    return GraspPose(mount, _vector(open_q), _vector(closed_q), yaw[0], yaw[1],
                     ("thumb", closing[0]), hover, kind,
                     f"{kind} d{depth:g} yaw{math.degrees(yaw[0]):.0f}")


def candidate_grasps(design: HandDesign, instance: ObjectInstance) -> tuple[GraspPose, ...]:
    """Every grasp the planner tries on `instance`: the scissor, then the wraps and
    pinches at each of `DEPTHS` and hand yaw choice."""
    out = [plan_grasp(design, instance)]
    for kind in ("wrap", "pinch"):
        for depth in DEPTHS:
            for yaw in _opposed_yaws(instance):
                out.append(opposed_grasp(design, instance, kind, depth, yaw))
    return tuple(out)


POSE_PITCHES: tuple[float, ...] = (math.radians(90.0), math.radians(45.0), math.radians(30.0))
"""Mount pitches of the extra scissors the goal-pose planner tries [rad]: the scissor's
pitch sets the angle of the held object's line in the palm's y-z plane (90 deg: along the
palm normal; 30 deg: near the fingers' direction)."""


def pose_candidates(design: HandDesign, instance: ObjectInstance) -> tuple[GraspPose, ...]:
    """The grasps the goal-pose planner tries (level `poses`): `candidate_grasps`, then the
    scissor at each of `POSE_PITCHES` it does not already use."""
    out = list(candidate_grasps(design, instance))
    have = out[0].mount[3]
    for pitch in POSE_PITCHES:
        if abs(pitch - have) > 1e-6:
            pose = plan_grasp(design, instance, pitch)
            out.append(replace(pose, label=f"scissor pitch{math.degrees(pitch):.0f}"))
    return tuple(out)
