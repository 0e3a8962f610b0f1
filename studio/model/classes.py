"""Default classes of the hand model: joint drives (gains, ranges, force limits) and contact.

One class per joint kind carries the joint range and the actuator's ctrlrange, gains and
force limit (Menagerie convention); `visual` geoms are drawn only, `collision` geoms collide,
and `pad` (every phalanx) has the compliant contact of the printed 83A pads. Gains are
ours, kept stable at the 4 ms step; the finger drives' force limits follow from the real
hand's motor (Dynamixel XC330-M288-T), its pulley and each tendon's moment arm at the joint
(`drive_limits`, derivation in docs/model.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from studio.design import HandDesign
from studio.geometry import dimensions as L
from studio.model.actuation import Actuation

__all__ = [
    "CREASE_DAMPING",
    "CREASE_STIFFNESS",
    "DENSITY",
    "DRIVES",
    "MOTOR_STALL_TORQUE",
    "MOUNT_MASS",
    "MOUNT_RANGE",
    "PULLEY_RADIUS",
    "PAD_SOLIMP",
    "PAD_SOLREF",
    "PAD_FRICTION",
    "Drive",
    "add_defaults",
    "drive_limits",
    "moment_arms",
]

DENSITY = 1190.0
"""NinjaFlex Edge 83A [kg/m^3], the material of palm and fingers (printed near solid)."""
PAD_FRICTION = (0.8, 0.005, 0.0001)
"""Hand geom friction (sliding, torsional [m], rolling [m]); contacts take the larger of the
two geoms', so the objects' 1.0 applies against the hand."""
PAD_SOLREF = (0.02, 1.0)
"""Pad contact (time constant [s], damping ratio): the default stiffness scale."""
PAD_SOLIMP = (0.6, 0.95, 0.004, 0.5, 2.0)
"""Pad contact impedance: it ramps from 0.6 to 0.95 over 4 mm of penetration, so a pad
yields a few mm under a firm squeeze like the printed 83A pads (default: 0.9, 0.95, 1 mm)."""
MOUNT_MASS = 0.5
"""Mass of the mount's moving end (wrist flange) [kg]; the hand adds about 0.25 kg."""
CREASE_STIFFNESS = 0.05
"""Elastic return of the PIP and DIP creases in `tendon` mode [N m/rad]."""
CREASE_DAMPING = 0.005
"""Damping of the PIP and DIP creases in `tendon` mode [N m s/rad]: about critical for the
PIP-DIP split, which the tendon servo (it sees only the sum) does not damp."""


MOTOR_STALL_TORQUE = 0.93
"""Stall torque of the Dynamixel XC330-M288-T at its recommended 5.0 V (1.8 A; ROBOTIS
e-manual: 0.69 N m at 3.7 V, 1.10 N m at 6.0 V; gear ratio 288.35:1) [N m]."""
PULLEY_RADIUS = 8.0
"""Radius of the motor pulley the tendons wind on (ours; the abduction pulley is
bidirectional, one side tendon winding on, the other off) [mm]."""


def moment_arms(design: HandDesign) -> dict[str, float]:
    """Tendon moment arm about each joint kind's axis [mm]: the channel's distance from the
    axis (`dimensions.channels`). Flexion tendons run on the pad side at `z` from the
    finger's midline, where the model's MCP, PIP and DIP hinges lie; the abduction pair runs
    at the sides at `x`, about the MCP's abduction axis."""
    ch = {c.name: c for c in L.channels(design)}
    return {"abd": abs(ch["abd_pos"].x), "mcp": abs(ch["mcp_flex"].z),
            "pip": abs(ch["pip_dip_flex"].z), "dip": abs(ch["pip_dip_flex"].z),
            "pipdip": abs(ch["pip_dip_flex"].z)}


def drive_limits(design: HandDesign) -> dict[str, float]:
    """Force limit of each finger drive [N m]: the motor's stall torque becomes a tendon
    tension of stall / pulley radius, which acts at the joint on the tendon's moment arm.
    One PIP-DIP tendon pulls both joints with the same tension (same arm), so the `pipdip`
    actuator (on the tendon q_pip + q_dip) and the joint mode's PIP and DIP servos share
    the limit. Losses in the channels are not modelled (an upper bound)."""
    tension = MOTOR_STALL_TORQUE / (PULLEY_RADIUS * 1e-3)  # [N]
    return {k: tension * arm * 1e-3 for k, arm in moment_arms(design).items()}


_LIMITS = drive_limits(HandDesign())  # the default (v5) section: 19 x 16 mm


@dataclass(frozen=True)
class Drive:
    """A position servo on one joint kind and the joint's passive properties."""

    kp: float
    """Position gain [N m/rad] (hinge) or [N/m] (slide)."""
    kv: float
    """Velocity gain of the servo [N m s/rad] or [N s/m]; about critical damping."""
    force: float
    """Force limit of the actuator, symmetric [N m] or [N]."""
    armature: float
    """Reflected inertia of the drive [kg m^2] or [kg]; keeps the 4 ms step stable."""


DRIVES: dict[str, Drive] = {
    # Fingers: force limits from `drive_limits` (shown for the default 19 x 16 mm section;
    # `add_defaults` recomputes them per design): 0.93 N m / 8 mm = 116 N of tendon tension
    # on a 6 mm flexion arm = 0.70 N m, on the 7.5 mm abduction arm = 0.87 N m. Gains (ours):
    # flexion servos reach the limit at ~40 deg of error, abduction at ~17 deg.
    "abd": Drive(kp=3.0, kv=0.04, force=_LIMITS["abd"], armature=1e-4),
    "mcp": Drive(kp=1.0, kv=0.03, force=_LIMITS["mcp"], armature=1e-4),
    "pip": Drive(kp=1.0, kv=0.02, force=_LIMITS["pip"], armature=1e-4),
    "dip": Drive(kp=1.0, kv=0.02, force=_LIMITS["dip"], armature=1e-4),
    "pipdip": Drive(kp=1.0, kv=0.02, force=_LIMITS["pipdip"], armature=0.0),
    # The arm (ours): stiff enough that 1 N on the object moves the hand by < 1 mm.
    "mount_slide": Drive(kp=2000.0, kv=120.0, force=40.0, armature=0.5),
    "mount_hinge": Drive(kp=30.0, kv=1.5, force=6.0, armature=0.02),
}
MOUNT_RANGE = {"mount_slide": (-0.25, 0.25), "mount_hinge": (-np.pi, np.pi)}
"""Mount joint and target ranges, relative to the home pose ([m] slides, [rad] hinges)."""
_RGBA_PART = (0.86, 0.89, 0.94, 1.0)
_RGBA_PAD = (0.35, 0.55, 0.85, 1.0)


def add_defaults(spec: mujoco.MjSpec, actuation: Actuation,
                 design: HandDesign | None = None) -> None:
    """Add the `dash` class tree to `spec`; the finger drives' force limits are those of
    `design`'s tendon moment arms (`drive_limits`; default: the `DRIVES` values)."""
    limits = drive_limits(design) if design is not None else {}
    root = spec.add_default("dash", spec.default)
    root.geom.density = DENSITY
    root.geom.friction = list(PAD_FRICTION)
    root.joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    vis = spec.add_default("visual", root)
    vis.geom.contype, vis.geom.conaffinity, vis.geom.group = 0, 0, 2
    vis.geom.density = 0.0
    vis.geom.rgba = _RGBA_PART
    spec.add_default("visual_pad", vis).geom.rgba = _RGBA_PAD
    col = spec.add_default("collision", root)
    col.geom.group = 3
    pad = spec.add_default("pad", col)
    pad.geom.solref = list(PAD_SOLREF)
    pad.geom.solimp = list(PAD_SOLIMP)
    pad.geom.condim = 4
    for kind, drive in DRIVES.items():
        cls = spec.add_default(kind, root)
        if kind in MOUNT_RANGE:
            lo, hi = MOUNT_RANGE[kind]
        elif kind == "pipdip":
            lo = 0.0
            hi = np.radians(L.JOINT_RANGES["pip"][1] + L.JOINT_RANGES["dip"][1])
        else:
            lo, hi = np.radians(L.JOINT_RANGES[kind])
        cls.joint.range = [lo, hi]
        cls.joint.armature = drive.armature
        if actuation == "tendon" and kind in ("pip", "dip"):
            cls.joint.stiffness = [CREASE_STIFFNESS, 0.0, 0.0]
            cls.joint.damping = [CREASE_DAMPING, 0.0, 0.0]
        cls.actuator.set_to_position(kp=drive.kp, kv=drive.kv)
        cls.actuator.ctrlrange = [lo, hi]
        force = limits.get(kind, drive.force)
        cls.actuator.forcerange = [-force, force]
        cls.actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
