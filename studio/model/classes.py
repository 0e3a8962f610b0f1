"""Default classes of the hand model: joint drives (gains, ranges, force limits) and contact.

One class per joint kind carries the joint range and the actuator's ctrlrange, gains and
force limit (Menagerie convention); `visual` geoms are drawn only, `collision` geoms collide,
and `pad` (every phalanx) has the compliant contact of the printed 83A pads. Gains are
ours, chosen from the real hand's motors and kept stable at the 4 ms step.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from studio.geometry import dimensions as L
from studio.model.actuation import Actuation

__all__ = [
    "CREASE_DAMPING",
    "CREASE_STIFFNESS",
    "DENSITY",
    "DRIVES",
    "MOUNT_MASS",
    "MOUNT_RANGE",
    "PAD_SOLIMP",
    "PAD_SOLREF",
    "PAD_FRICTION",
    "Drive",
    "add_defaults",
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
    # Fingers (ours): an XC330-M288 (0.9 N m stall) through a tendon on a ~6 mm moment arm
    # gives roughly 0.5 N m at a flexion joint; the servo reaches it at ~30 deg of error.
    # Abduction: the bidirectional pulley (r ~ 8 mm) pulls the side tendons on a 7.5 mm lever,
    # so nearly the motor's stall torque reaches the MCP; the two-finger scissor pinch that
    # lifts the 110-190 g benchmark objects needs it (0.3 N m lifted none, 0.6 N m 81%).
    "abd": Drive(kp=3.0, kv=0.04, force=0.9, armature=1e-4),
    "mcp": Drive(kp=1.0, kv=0.03, force=0.5, armature=1e-4),
    "pip": Drive(kp=1.0, kv=0.02, force=0.5, armature=1e-4),
    "dip": Drive(kp=1.0, kv=0.02, force=0.5, armature=1e-4),
    "pipdip": Drive(kp=1.0, kv=0.02, force=0.5, armature=0.0),
    # The arm (ours): stiff enough that 1 N on the object moves the hand by < 1 mm.
    "mount_slide": Drive(kp=2000.0, kv=120.0, force=40.0, armature=0.5),
    "mount_hinge": Drive(kp=30.0, kv=1.5, force=6.0, armature=0.02),
}
MOUNT_RANGE = {"mount_slide": (-0.25, 0.25), "mount_hinge": (-np.pi, np.pi)}
"""Mount joint and target ranges, relative to the home pose ([m] slides, [rad] hinges)."""
_RGBA_PART = (0.86, 0.89, 0.94, 1.0)
_RGBA_PAD = (0.35, 0.55, 0.85, 1.0)


def add_defaults(spec: mujoco.MjSpec, actuation: Actuation) -> None:
    """Add the `dash` class tree to `spec`."""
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
        cls.actuator.forcerange = [-drive.force, drive.force]
        cls.actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
