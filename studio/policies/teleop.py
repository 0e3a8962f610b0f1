"""Teleoperation: a person drives the hand (mount pose, grasp and spread synergies, per-finger
closure) and the task sees it as a Policy; the studio's "Try by hand" panel is its interface.

The command is absolute: where the palm centre should be and how the hand is turned, how far
each finger is closed. `TeleopPolicy.act` turns it into the task's actions: mount actions are
deltas toward the commanded targets (the mount moves at most at the task's mount speed, so a
fast drag is followed, not teleported), hand actions set the synergy's joint targets.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from studio.design import FINGERS, HandDesign
from studio.errors import SimError
from studio.geometry.dimensions import finger_frame
from studio.model.hand import FINGER_JOINTS, HOME
from studio.task.definition import TaskConfig

if TYPE_CHECKING:
    from studio.task.env import Task

__all__ = [
    "SYNERGY_FLEX",
    "SYNERGY_SPREAD",
    "TELEOP_CONFIG",
    "HandCommand",
    "TeleopPolicy",
    "finger_targets",
    "mount_targets",
    "push_direction",
    "spread_signs",
]

SYNERGY_FLEX: dict[str, float] = {"mcp": 70.0, "pip": 80.0, "dip": 60.0}
"""Flexion of each joint kind at closure 1 [deg] (the physics preview's grasp synergy)."""
SYNERGY_SPREAD = 20.0
"""Abduction of the index and ring fingers at spread +-1 [deg] (the joint's limit)."""
TELEOP_CONFIG = TaskConfig(episode_s=3600.0, force_onset_s=0.0, object_xy_range=0.0,
                           object_yaw_range=0.0)
"""The task a person plays in: the object rests at its home pose (no random offset or yaw),
an hour-long episode, and a push applies from the moment it is set (no force onset)."""


@dataclass(frozen=True)
class HandCommand:
    """What the person asks of the hand; every field absolute."""

    position: tuple[float, float, float] = HOME
    """Palm centre (the mount's origin) in the scene's world frame [m]; `HOME` at rest."""
    wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    """Mount orientation relative to the home pose (palm down), world frame [quaternion]."""
    grasp: float = 0.0
    """Grasp synergy: 0 open, 1 every finger at `SYNERGY_FLEX` [1]."""
    spread: float = 0.0
    """Spread synergy: abduction of every finger, -1..1 of `SYNERGY_SPREAD` [1]."""
    fingers: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Closure added to the grasp per finger, FINGERS order (index, middle, ring, thumb),
    -1..1; each finger's closure is clipped to 0..1 [1]."""

    def __post_init__(self) -> None:
        for name, values, n in (("position", self.position, 3), ("wxyz", self.wxyz, 4),
                                ("fingers", self.fingers, len(FINGERS))):
            arr = np.asarray(values, dtype=float)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise SimError(f"hand command {name} = {values!r}; needs {n} finite numbers")
            object.__setattr__(self, name, tuple(float(x) for x in arr))
        if np.linalg.norm(self.wxyz) < 1e-9:
            raise SimError("hand command wxyz = (0, 0, 0, 0); needs a non-zero quaternion")
        for name, lo, hi in (("grasp", 0.0, 1.0), ("spread", -1.0, 1.0)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise SimError(f"hand command {name} = {v!r}; allowed [{lo:g}, {hi:g}]")
        for f, v in zip(FINGERS, self.fingers, strict=True):
            if not -1.0 <= v <= 1.0:
                raise SimError(f"hand command {f} closure = {v!r}; allowed [-1, 1]")


def _euler_zyx(rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two (yaw, pitch, roll) with rot = Rz(yaw) Ry(pitch) Rx(roll) [rad], (3,) each."""
    pitch = math.asin(max(-1.0, min(1.0, -float(rot[2, 0]))))
    if abs(math.cos(pitch)) < 1e-6:  # gimbal lock: yaw and roll share one axis; roll 0
        yaw = math.atan2(-float(rot[0, 1]), float(rot[1, 1]))
        a = np.array([yaw, pitch, 0.0])
        return a, a
    yaw = math.atan2(float(rot[1, 0]), float(rot[0, 0]))
    roll = math.atan2(float(rot[2, 1]), float(rot[2, 2]))
    a = np.array([yaw, pitch, roll])
    b = np.array([yaw + math.pi, math.pi - pitch, roll + math.pi])
    return a, b


def _nearest_turn(angle: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """`angle` plus the multiple of 2 pi that brings it nearest to `ref` [rad]."""
    return angle + 2.0 * math.pi * np.round((ref - angle) / (2.0 * math.pi))


def mount_targets(position: Sequence[float], wxyz: Sequence[float],
                  previous: np.ndarray | None = None) -> np.ndarray:
    """The six mount targets (x, y, z [m] relative to `HOME`; yaw, pitch, roll [rad]) that put
    the palm centre at `position` turned by `wxyz` from the palm-down home pose, (6,).

    The mount chain is R = Rz(yaw) Ry(pitch) Rx(roll) (studio.model.hand); of the two angle
    triples for one rotation, and of their 2 pi turns, the one nearest `previous` (the
    current targets) is returned, so a gizmo turned past 180 deg does not spin the arm back.
    Targets are not clipped here (the policy clips them to the actuators' ranges).
    """
    rot = np.zeros(9)
    q = np.asarray(wxyz, dtype=float)
    mujoco.mju_quat2Mat(rot, q / np.linalg.norm(q))
    ref = np.zeros(3) if previous is None else np.asarray(previous, dtype=float)[3:6]
    options = [_nearest_turn(a, ref) for a in _euler_zyx(rot.reshape(3, 3))]
    angles = min(options, key=lambda a: float(np.abs(a - ref).sum()))
    return np.concatenate([np.asarray(position, dtype=float) - np.asarray(HOME), angles])


def spread_signs(design: HandDesign) -> tuple[float, ...]:
    """Abduction direction of each finger (FINGERS order) under the spread synergy [1]:
    spread > 0 fans the index and ring fingers away from the middle finger (palm x), so
    spread < 0 closes them on each other like scissors; the middle finger and the thumb do
    not spread (0)."""
    x_mid = design.finger_base("middle")[0]
    out = []
    for f in FINGERS:
        if f in ("middle", "thumb"):
            out.append(0.0)
            continue
        # A positive abduction turns the finger about Z' (the palm normal): its tip moves
        # along -X', whose palm x is -rotation[0, 0].
        away = math.copysign(1.0, design.finger_base(f)[0] - x_mid)
        out.append(away * math.copysign(1.0, -float(finger_frame(design, f).rotation[0, 0])))
    return tuple(out)


def finger_targets(grasp: float, spread: float, fingers: Sequence[float] = (0.0,) * 4,
                   signs: Sequence[float] = (0.0,) * 4) -> np.ndarray:
    """The 16 joint targets (FINGERS x abd, mcp, pip, dip) of the synergies [rad], (16,):
    finger f closes by c = clip(grasp + fingers[f], 0, 1), each flexion joint to c times
    `SYNERGY_FLEX`; its abduction is spread times `SYNERGY_SPREAD` times `signs[f]`
    (`spread_signs` of the design)."""
    out = np.zeros(len(FINGERS) * len(FINGER_JOINTS))
    for i in range(len(FINGERS)):
        c = min(1.0, max(0.0, float(grasp) + float(fingers[i])))
        for j, k in enumerate(FINGER_JOINTS):
            deg = (SYNERGY_SPREAD * float(spread) * float(signs[i]) if k == "abd"
                   else c * SYNERGY_FLEX[k])
            out[i * len(FINGER_JOINTS) + j] = math.radians(deg)
    return out


def push_direction(azimuth: float, elevation: float) -> np.ndarray:
    """Unit vector in the world frame [1], (3,): `azimuth` [deg] about +z from +x (the way the
    fingers point at the home pose), `elevation` [deg] above the table plane."""
    az, el = math.radians(azimuth), math.radians(elevation)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


@dataclass
class _Targets:
    mount: np.ndarray = field(default_factory=lambda: np.zeros(6))  # (6,) [m, rad]
    hand: np.ndarray = field(default_factory=lambda: np.zeros(16))  # (16,) joints [rad]


class TeleopPolicy:
    """The person's `HandCommand` as a Policy of `task` (one row or many, all alike).

    `command` may be called from any thread; `act` reads the latest command. Mount actions
    move the observed mount targets toward the commanded ones at the task's mount speed;
    hand actions put every hand actuator at its joints' synergy targets (the tendon mode's
    PIP-DIP actuator takes the sum of the PIP and DIP targets), clipped to its ctrlrange.
    """

    def __init__(self, task: Task) -> None:
        if task.design is None:
            raise SimError("teleoperation needs a task of a design "
                           "(studio.policies.place.task_for)")
        scene, cfg = task.scene, task.config
        self._signs = spread_signs(task.design)
        self._nm = scene.n_mount_act
        if self._nm != 6:
            raise SimError(f"teleoperation needs the 6-DoF mount; the scene has {self._nm} "
                           "mount actuators")
        self._lo, self._hi = scene.ctrlrange[:, 0], scene.ctrlrange[:, 1]
        self._rate = np.where(scene.mount_is_slide, cfg.mount_speed,
                              cfg.mount_turn_rate) * cfg.control_dt
        joints = [f"{f}_{k}" for f in FINGERS for k in FINGER_JOINTS]
        self._hand = np.zeros((len(scene.actuators) - self._nm, len(joints)))  # (hand acts, 16)
        for i, name in enumerate(scene.actuators[self._nm:]):
            joint = name.removesuffix("_act")
            for part in {joint.replace("pipdip", "pip"), joint.replace("pipdip", "dip")}:
                if part in joints:
                    self._hand[i, joints.index(part)] = 1.0
        self._target_slice = task.layout.obs_slice("mount_target")
        self._lock = threading.Lock()
        self._cmd = HandCommand()
        self._targets = _Targets()
        self.command(self._cmd)

    @property
    def current(self) -> HandCommand:
        """The latest command."""
        with self._lock:
            return self._cmd

    def command(self, cmd: HandCommand) -> None:
        """Make `cmd` the command the next action follows."""
        with self._lock:
            mount = mount_targets(cmd.position, cmd.wxyz, self._targets.mount)
            hand = finger_targets(cmd.grasp, cmd.spread, cmd.fingers, self._signs)
            self._cmd = cmd
            self._targets = _Targets(np.clip(mount, self._lo[:6], self._hi[:6]), hand)

    def targets(self) -> np.ndarray:
        """Actuator targets of the command in action order (mount, then hand) [m, rad],
        clipped to each actuator's ctrlrange, (act_dim,)."""
        with self._lock:
            t = self._targets
        return np.clip(np.concatenate([t.mount, self._hand @ t.hand]), self._lo, self._hi)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions [N, act_dim] that follow the command from observations [N, obs_dim]."""
        targets = self.targets()
        nm = self._nm
        out = np.empty((obs.shape[0], targets.size))
        out[:, :nm] = (targets[:nm] - obs[:, self._target_slice]) / self._rate
        lo, hi = self._lo[nm:], self._hi[nm:]
        out[:, nm:] = 2.0 * (targets[nm:] - lo) / (hi - lo) - 1.0
        return np.clip(out, -1.0, 1.0)
