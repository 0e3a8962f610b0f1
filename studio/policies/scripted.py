"""Scripted grasp-and-lift: a design-aware, open-loop controller (the graspability check).

For each object instance a grasp pose is planned once per design (`grasp_plan`: a scissor
pinch between two fingers, and why). At run time `ScriptedGrasp.targets` only moves that pose
to the object's position and yaw (modulo the object's symmetry) and follows a fixed timeline:
approach above the object, descend, close, lift, hold. It is stateless and vectorized over a
batch, so the task can run it as a policy on its observations. Targets are in joint space:
mount targets relative to the home pose (`hand_model.MOUNT_JOINTS` order, [m] and [rad]) and
16 finger joint targets (FINGERS x abd, mcp, pip, dip, [rad]); `finger_ctrl` maps them to the
`tendon` actuators.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from studio.design import FINGERS, HandDesign
from studio.model.grasp_plan import GraspPose, plan_grasp
from studio.model.hand import HOME, Actuation, actuator_names, check_actuation
from studio.model.objects import INSTANCES, ObjectInstance

__all__ = [
    "LIFT_THRESHOLD",
    "TIMELINE",
    "GraspResult",
    "ScriptedGrasp",
    "Timeline",
    "finger_ctrl",
    "lift_rates",
    "run_grasp",
]


@dataclass(frozen=True)
class Timeline:
    """Phase end times of the scripted grasp [s]."""

    approach: float = 0.6
    """Move above the object, fingers open."""
    descend: float = 1.1
    """Lower the hand to the grasp height."""
    close: float = 1.7
    """Close the jaws onto the object and squeeze."""
    lift: float = 2.5
    """Raise the hand by `lift_height`."""
    end: float = 3.0
    """Hold; the lift is judged here."""
    lift_height: float = 0.12
    """How far the hand rises [m]."""


TIMELINE = Timeline()
LIFT_THRESHOLD = 0.05
"""Lift height that counts as lifted [m]: only a held object is that far off the table."""


def _smooth(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


class ScriptedGrasp:
    """The scripted controller of one design, for all 18 instances."""

    def __init__(self, design: HandDesign, timeline: Timeline = TIMELINE) -> None:
        self.design = design
        self.timeline = timeline
        self.poses: tuple[GraspPose, ...] = tuple(plan_grasp(design, inst)
                                                  for inst in INSTANCES)
        self._mount = np.array([p.mount for p in self.poses])  # (18, 4): x, y, z, pitch
        self._open = np.array([p.open for p in self.poses])  # (18, 16)
        self._closed = np.array([p.closed for p in self.poses])  # (18, 16)
        self._yaw_period = np.array([p.yaw_period for p in self.poses])  # (18,)
        self._yaw_offset = np.array([p.yaw_offset for p in self.poses])  # (18,)
        self._hover = np.array([p.hover for p in self.poses])  # (18,)

    def hand_yaw(self, index: np.ndarray, obj_yaw: np.ndarray) -> np.ndarray:
        """Hand yaw for objects of `index` at `obj_yaw`: the grasp axis modulo the object's
        symmetry, chosen nearest to 0 [rad], shape (B,)."""
        period = self._yaw_period[index]
        raw = obj_yaw + self._yaw_offset[index]
        wrapped = raw - period * np.round(raw / np.where(period > 0, period, 1.0))
        return np.where(period > 0, wrapped, 0.0)

    def targets(self, index: np.ndarray, obj_pos: np.ndarray, obj_yaw: np.ndarray,
                t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mount targets (B, 6) and finger joint targets (B, 16) at time `t` (B,) [s].

        Args:
          index: object instance index into `INSTANCES`, (B,).
          obj_pos: object centre in the world [m], (B, 3); only x, y are used.
          obj_yaw: object yaw about world z [rad], (B,).
          t: time since the start of the grasp [s], (B,).
        """
        index = np.asarray(index, dtype=int)
        obj_pos = np.asarray(obj_pos, dtype=float)
        t = np.asarray(t, dtype=float)
        tl = self.timeline
        yaw = self.hand_yaw(index, np.asarray(obj_yaw, dtype=float))
        rel = self._mount[index]  # (B, 4)
        c, s = np.cos(yaw), np.sin(yaw)
        px = obj_pos[:, 0] + c * rel[:, 0] - s * rel[:, 1] - HOME[0]
        py = obj_pos[:, 1] + s * rel[:, 0] + c * rel[:, 1] - HOME[1]
        pz = rel[:, 2] - HOME[2]
        go = _smooth(t / tl.approach)
        down = _smooth((t - tl.approach) / (tl.descend - tl.approach))
        up = _smooth((t - tl.close) / (tl.lift - tl.close))
        hover = self._hover[index] - HOME[2]
        z = (1.0 - down) * hover + down * pz + tl.lift_height * up
        mount = np.zeros((len(t), 6))
        mount[:, 0], mount[:, 1] = go * px, go * py
        mount[:, 2] = go * z
        mount[:, 3], mount[:, 4] = go * yaw, go * rel[:, 3]
        shut = _smooth((t - tl.descend) / (tl.close - tl.descend))[:, None]
        fingers = go[:, None] * ((1.0 - shut) * self._open[index] + shut * self._closed[index])
        return mount, fingers


@dataclass(frozen=True)
class GraspResult:
    """Outcome of one scripted grasp."""

    lifted: bool
    """Object centre at least `LIFT_THRESHOLD` above its rest height at the end."""
    height: float
    """Object centre height above its rest height at the end [m]."""
    warnings: int
    """MuJoCo warnings raised during the run."""


def finger_ctrl(fingers: np.ndarray, actuation: Actuation = "joint") -> np.ndarray:
    """Map 16 finger joint targets (B, 16) to the hand's actuator controls: unchanged for
    `joint`, (B, 12) per finger (abd, mcp, pip + dip) for `tendon`."""
    check_actuation(actuation)
    if actuation == "joint":
        return fingers
    q = fingers.reshape(len(fingers), len(FINGERS), 4)
    return np.stack([q[..., 0], q[..., 1], q[..., 2] + q[..., 3]], axis=-1).reshape(
        len(fingers), -1)


def run_grasp(controller: ScriptedGrasp, instance: ObjectInstance, model: mujoco.MjModel,
              data: mujoco.MjData, obj_xy: tuple[float, float] = (0.0, 0.0),
              obj_yaw: float = 0.0, seen: tuple[float, float, float] | None = None,
              actuation: Actuation = "joint") -> GraspResult:
    """Run the script on a `scene_spec(design, instance, actuation)` model.

    The object starts at rest at `obj_xy`, `obj_yaw`; the controller is told `seen`
    = (x, y, yaw), the true pose unless given (to test perception errors).
    """
    mujoco.mj_resetData(model, data)
    adr = model.joint("object_free").qposadr[0]
    data.qpos[adr:adr + 3] = [obj_xy[0], obj_xy[1], instance.rest_height]
    data.qpos[adr + 3:adr + 7] = [np.cos(0.5 * obj_yaw), 0.0, 0.0, np.sin(0.5 * obj_yaw)]
    names = actuator_names(actuation)
    act = np.array([model.actuator(n).id for n in names])
    sx, sy, syaw = seen if seen is not None else (obj_xy[0], obj_xy[1], obj_yaw)
    idx, pos, yaw = np.array([instance.index]), np.array([[sx, sy, 0.0]]), np.array([syaw])
    steps = int(round(controller.timeline.end / model.opt.timestep))
    for _ in range(steps):
        mount, fingers = controller.targets(idx, pos, yaw, np.array([data.time]))
        data.ctrl[act] = np.concatenate([mount[0], finger_ctrl(fingers, actuation)[0]])
        mujoco.mj_step(model, data)
    height = float(data.body("object").xpos[2] - instance.rest_height)
    warnings = int(sum(w.number for w in data.warning))
    return GraspResult(bool(height > LIFT_THRESHOLD), height, warnings)


def lift_rates(design: HandDesign, tries: int = 8, seed: int = 0,
               instances: Sequence[ObjectInstance] = INSTANCES, radius: float = 0.03,
               position_noise: float = 0.003, yaw_noise: float = 0.05,
               actuation: Actuation = "joint") -> dict[str, float]:
    """Fraction of `tries` scripted grasps that lift each instance [0, 1], by instance key.

    Each try puts the object at a random position within `radius` [m] of the origin and a
    random yaw, and tells the controller that pose with Gaussian errors of `position_noise`
    [m] and `yaw_noise` [rad] (so a rate says how forgiving the grasp is, not only whether
    it exists). Deterministic for a given seed.
    """
    from studio.model.scene import scene_spec

    rng = np.random.default_rng(seed)
    controller = ScriptedGrasp(design)
    out: dict[str, float] = {}
    for inst in instances:
        model = scene_spec(design, inst, actuation).compile()
        data = mujoco.MjData(model)
        wins = 0
        for _ in range(tries):
            r, a = radius * np.sqrt(rng.random()), 2 * np.pi * rng.random()
            x, y, yaw = r * np.cos(a), r * np.sin(a), 2 * np.pi * rng.random()
            seen = (x + position_noise * rng.standard_normal(),
                    y + position_noise * rng.standard_normal(),
                    yaw + yaw_noise * rng.standard_normal())
            wins += run_grasp(controller, inst, model, data, (x, y), yaw, seen,
                              actuation).lifted
        out[inst.key] = wins / tries
    return out
