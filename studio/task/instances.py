"""SceneModels: one compiled task model per object instance, with the task's sensors and indices.

The thin adapter between the geometry package (`scene_spec`, `INSTANCES`) and the task. It
reads the model only by the names the geometry package promises (docs/model.md,
MuJoCo Menagerie conventions): mount joints `mount_*` with actuators `mount_*`, finger joints
`<finger>_abd|_mcp|_pip|_dip`, a free body `object`, sites `<finger>_tip` and `palm_center`.
It adds frame sensors measured in the palm frame (fingertips, object pose and velocity), so
observations come out of the batched rollout without a Python loop over simulations.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property, partial

import mujoco
import numpy as np

from studio.design import FINGERS, HandDesign
from studio.errors import SimError
from studio.task.backend import STATE_SPEC, state_offsets

__all__ = ["FINGER_JOINTS", "InstanceSpec", "SceneModels", "ablate_spec", "benchmark_instances"]

FINGER_JOINTS: tuple[str, ...] = tuple(
    f"{f}_{j}" for f in FINGERS for j in ("abd", "mcp", "pip", "dip")
)
"""The 16 hand joints in observation order."""
PINCH_POSE: dict[str, tuple[float, float, float]] = {
    "finger": (0.8, 0.6, 0.3),
    "thumb": (0.3, 0.2, 0.1),
}
"""MCP, PIP, DIP flexion [rad] of the fingers and the thumb in the pinch pose whose
fingertips define the grasp centre of an instance without a planned grasp (abduction 0):
midway between the thumb tip and the mean of the other fingertips."""
SETTLE_S = 0.4
"""Time the object and hand settle under gravity before the first episode state is taken [s]."""


@dataclass(frozen=True)
class InstanceSpec:
    """One object instance of the benchmark, as the task needs it."""

    name: str
    """Instance name, unique among the benchmark's instances (one-hot order is list order)."""
    build: Callable[[], mujoco.MjSpec] = field(compare=False)
    """Builds the scene (hand, table, this object) as an uncompiled MjSpec."""
    symmetries: np.ndarray = field(compare=False)
    """Rotations (object frame) that map the object onto itself, [K, 4] (identity included)."""
    axis: np.ndarray | None = field(default=None, compare=False)
    """Axis (object frame) of a continuous rotational symmetry, [3]; None if there is none."""
    grasp_qpos: Callable[[], dict[str, float]] | None = field(default=None, compare=False)
    """Joint values (by joint name) of a grasp that holds the object resting at its home
    pose; the object's centre in the palm frame there is the goal centre. None: the
    PINCH_POSE fingertips define it."""
    full_symmetry: bool = False
    """Every rotation maps the object onto itself (a sphere): the rotation error is 0."""
    object: str = ""
    """Object name (barbell, board, ...); empty means the instance name."""
    scale: float = 1.0
    """Uniform scale of the object [1]."""
    rest_height: float = 0.0
    """Height of the object's centre above the table when it rests at identity [m]: its
    half-size along the table normal, which moves its goal centre off the palm face."""
    ablate: tuple[str, ...] = ()
    """Ablations `build` applies to the hand (`TaskConfig.ablate`)."""


def ablate_spec(spec: mujoco.MjSpec, ablate: Sequence[str]) -> mujoco.MjSpec:
    """Apply diagnostic ablations to a scene spec in place and return it: `thumb` sets
    contype and conaffinity of every geom on the thumb's bodies (`thumb_*`) to 0, so the
    thumb touches nothing (object, table, fingers)."""
    from studio.task.definition import ABLATIONS

    for name in ablate:
        if name not in ABLATIONS:
            raise SimError(f"ablation {name!r} is unknown; allowed: {', '.join(ABLATIONS)}")
    if "thumb" in ablate:
        bodies = [b for b in spec.bodies if b.name.startswith("thumb_")]
        if not bodies:
            raise SimError("ablation 'thumb': the scene has no thumb bodies (thumb_*)")
        for body in bodies:
            for geom in body.geoms:
                geom.contype, geom.conaffinity = 0, 0
    return spec


def _scene(design: HandDesign, instance: object, actuation: str,
           ablate: tuple[str, ...]) -> mujoco.MjSpec:
    from studio.model.scene import scene_spec

    spec = scene_spec(design, instance, actuation=actuation)  # type: ignore[arg-type]
    return ablate_spec(spec, ablate)


def benchmark_instances(design: HandDesign, actuation: str = "joint",
                        objects: Sequence[str] | None = None,
                        scales: Sequence[float] | None = None,
                        ablate: Sequence[str] = ()) -> tuple[InstanceSpec, ...]:
    """The benchmark's instances (`studio.model.objects.INSTANCES` order) for a hand.

    Args:
      design: the hand.
      actuation: joint or tendon.
      objects: keep only these object names (default all six).
      scales: keep only these scales (default 0.75, 1, 1.25).
      ablate: diagnostic ablations of the hand (`ablate_spec`).
    """
    from studio.model import objects as O

    for name in objects or ():
        if name not in O.OBJECTS:
            raise SimError(f"unknown object {name!r}; allowed: {', '.join(O.OBJECTS)}")
    for sc in scales or ():
        if not any(math.isclose(float(sc), v) for v in O.SCALES):
            raise SimError(f"object scale {sc!r} is not allowed; allowed: "
                           f"{', '.join(f'{v:g}' for v in O.SCALES)}")
    ablate = tuple(sorted(set(ablate)))
    out = []
    for inst in O.INSTANCES:
        if objects and inst.name not in objects:
            continue
        if scales and not any(math.isclose(inst.scale, float(v)) for v in scales):
            continue
        out.append(InstanceSpec(
            name=inst.key,
            build=partial(_scene, design, inst, actuation, ablate),
            symmetries=O.symmetry_quats(inst),
            axis=None if inst.axis is None else np.asarray(inst.axis, dtype=float),
            grasp_qpos=partial(_planned_grasp, design, inst),
            full_symmetry=inst.full_symmetry, object=inst.name, scale=inst.scale,
            rest_height=inst.rest_height, ablate=ablate))
    return tuple(out)


def _planned_grasp(design: HandDesign, instance: object) -> dict[str, float]:
    """Joint values of the scripted grasp (`studio.model.grasp_plan`) closed on the instance at
    the origin: its mount pose (yaw 0) and the 16 finger targets of the squeeze."""
    from studio.model.grasp_plan import plan_grasp
    from studio.model.hand import HOME

    pose = plan_grasp(design, instance)  # type: ignore[arg-type]
    x, y, z, pitch = pose.mount
    out = {"mount_x": x - HOME[0], "mount_y": y - HOME[1], "mount_z": z - HOME[2],
           "mount_pitch": pitch}
    out.update(zip(FINGER_JOINTS, pose.closed, strict=True))
    return out


def all_instance_names() -> tuple[str, ...]:
    """Names of all benchmark instances: the one-hot order of every task."""
    from studio.model.objects import INSTANCES

    return tuple(i.key for i in INSTANCES)


def _add_sensors(spec: mujoco.MjSpec, contacts: bool = False) -> None:
    # XBODY: the body frame itself (mjOBJ_BODY would be its inertial frame, whose axes are
    # the principal axes of inertia: the barbell's quaternion came out turned 90 deg).
    site, body = mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_XBODY
    S = mujoco.mjtSensor
    for f in FINGERS:
        spec.add_sensor(name=f"task_{f}_tip", type=S.mjSENS_FRAMEPOS, objtype=site,
                        objname=f"{f}_tip", reftype=site, refname="palm_center")
    for name, kind in (("pos", S.mjSENS_FRAMEPOS), ("quat", S.mjSENS_FRAMEQUAT),
                       ("linvel", S.mjSENS_FRAMELINVEL)):
        spec.add_sensor(name=f"task_object_{name}", type=kind, objtype=body, objname="object",
                        reftype=site, refname="palm_center")
    if contacts:
        # Contact counts (MuJoCo's contact sensor, data "found"): the object against the
        # hand (the subtree of the mount body) and against the world's geoms (the table).
        obj, sub = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_XBODY
        for name, reftype, ref in (("hand", sub, "mount"), ("table", obj, "world")):
            sensor = spec.add_sensor(name=f"task_object_{name}", type=S.mjSENS_CONTACT,
                                     objtype=obj, objname="object", reftype=reftype,
                                     refname=ref)
            sensor.intprm[:3] = [1, 0, 1]  # data found, no reduction, one slot


def _need(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str, what: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise SimError(f"the scene model has no {what} {name!r}; the task needs it")
    return int(i)


class SceneModels:
    """Compiled models of a list of instances and the indices the task reads them by.

    All instances share the hand, so indices (qpos/dof addresses, actuator order, sensor
    addresses) are those of the first model and are checked to agree in every other.
    """

    def __init__(self, instances: Sequence[InstanceSpec], contacts: bool = True) -> None:
        """`contacts` adds the object-hand and object-table contact sensors (level place
        reads both; level grasp reads the hand's to tell when an object has left it)."""
        if not instances:
            raise SimError("a task needs at least one object instance")
        self.instances = tuple(instances)
        self.models: list[mujoco.MjModel] = []
        for inst in self.instances:
            spec = inst.build()
            for kind, name in (("body", "object"), ("site", "palm_center"),
                               *(("site", f"{f}_tip") for f in FINGERS)):
                if getattr(spec, kind)(name) is None:
                    raise SimError(f"the scene model has no {kind} {name!r}; the task needs it")
            if contacts and spec.body("mount") is None:
                raise SimError("the scene model has no body 'mount'; the task's contact "
                               "sensors need it (the object against the hand)")
            _add_sensors(spec, contacts)
            try:
                self.models.append(spec.compile())
            except ValueError as exc:
                raise SimError(f"the scene of {inst.name!r} does not compile: {exc}") from None
        m = self.models[0]
        J = mujoco.mjtObj.mjOBJ_JOINT
        self.mount_joints = tuple(
            m.joint(i).name for i in range(m.njnt) if m.joint(i).name.startswith("mount_"))
        if not self.mount_joints:
            raise SimError("the scene model has no mount joints (names mount_*)")
        jid = [_need(m, J, n, "joint") for n in (*self.mount_joints, *FINGER_JOINTS)]
        mj, fj = jid[: len(self.mount_joints)], jid[len(self.mount_joints):]
        self.mount_qadr, self.mount_vadr = m.jnt_qposadr[mj].copy(), m.jnt_dofadr[mj].copy()
        self.mount_is_slide = m.jnt_type[mj] == mujoco.mjtJoint.mjJNT_SLIDE
        self.finger_qadr, self.finger_vadr = m.jnt_qposadr[fj].copy(), m.jnt_dofadr[fj].copy()
        self.object_body = _need(m, mujoco.mjtObj.mjOBJ_BODY, "object", "body")
        jnt = m.body_jntadr[self.object_body]
        if jnt < 0 or m.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise SimError("the scene's body 'object' needs a free joint")
        self.object_qadr = int(m.jnt_qposadr[jnt])
        self.object_vadr = int(m.jnt_dofadr[jnt])
        names = [m.actuator(i).name for i in range(m.nu)]
        mount_act = [i for i, n in enumerate(names) if n.startswith("mount_")]
        hand_act = [i for i, n in enumerate(names) if not n.startswith("mount_")]
        self.actuator_order = np.array(mount_act + hand_act, dtype=int)  # action -> actuator
        self.actuators = tuple(names[i] for i in self.actuator_order)
        self.n_mount_act = len(mount_act)
        # Mount actuators drive mount joints one to one, in the same order.
        if self.n_mount_act != len(self.mount_joints):
            raise SimError(f"{len(self.mount_joints)} mount joints but {self.n_mount_act} mount "
                           "actuators; each mount joint needs one position actuator")
        self.ctrlrange = m.actuator_ctrlrange[self.actuator_order].copy()  # (nu, 2)
        if not np.all(m.actuator_ctrllimited[self.actuator_order]):
            raise SimError("every actuator needs a ctrlrange; the task maps [-1, 1] onto it")
        self.sensor_adr = {m.sensor(i).name: int(m.sensor_adr[i]) for i in range(m.nsensor)
                           if m.sensor(i).name.startswith("task_")}
        self.offsets = state_offsets(m)
        for other, inst in zip(self.models[1:], self.instances[1:], strict=True):
            if (other.nq, other.nv, other.nu) != (m.nq, m.nv, m.nu) or any(
                    other.actuator(i).name != names[i] for i in range(m.nu)):
                raise SimError(f"the scene of {inst.name!r} has another hand than "
                               f"{self.instances[0].name!r}; all instances share one hand")
        self.initial_state, self.initial_ctrl, self.rest_z, self.table_z = [], [], [], []
        for model, inst in zip(self.models, self.instances, strict=True):
            s, c, rest, table = self._settle(model, inst.name)
            self.initial_state.append(s)
            self.initial_ctrl.append(c)
            self.rest_z.append(rest)
            self.table_z.append(table)

    @cached_property
    def grasp_center(self) -> np.ndarray:
        """Where each instance's planned grasp holds it in the palm frame [m],
        [n_instances, 3] (`InstanceSpec.grasp_qpos`); a property of the design, so never
        the task's goal (`Task.goal_center`). Computed on first use."""
        return np.array([self._grasp_center(model, inst) for model, inst in
                         zip(self.models, self.instances, strict=True)])

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(i.name for i in self.instances)

    def index(self, name: str) -> int:
        """Position of an instance (its one-hot index)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise SimError(f"unknown object instance {name!r}; "
                           f"allowed: {', '.join(self.names)}") from None

    @staticmethod
    def _grasp_center(m: mujoco.MjModel, inst: InstanceSpec) -> np.ndarray:
        d = mujoco.MjData(m)
        if inst.grasp_qpos is not None:
            for name, q in inst.grasp_qpos().items():
                d.qpos[m.jnt_qposadr[_need(m, mujoco.mjtObj.mjOBJ_JOINT, name, "joint")]] = q
            mujoco.mj_kinematics(m, d)
            palm = m.site("palm_center").id
            rot, origin = d.site_xmat[palm].reshape(3, 3), d.site_xpos[palm]
            return rot.T @ (d.body("object").xpos - origin)
        for f in FINGERS:
            pose = PINCH_POSE["thumb" if f == "thumb" else "finger"]
            for j, q in zip(("mcp", "pip", "dip"), pose, strict=True):
                d.qpos[m.jnt_qposadr[m.joint(f"{f}_{j}").id]] = q
        mujoco.mj_kinematics(m, d)
        palm = m.site("palm_center").id
        rot, origin = d.site_xmat[palm].reshape(3, 3), d.site_xpos[palm]
        tips = np.array([rot.T @ (d.site(f"{f}_tip").xpos - origin) for f in FINGERS])
        thumb = tips[FINGERS.index("thumb")]
        others = np.delete(tips, FINGERS.index("thumb"), axis=0).mean(axis=0)
        return 0.5 * (thumb + others)

    def _settle(self, m: mujoco.MjModel, name: str) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Let hand and object settle from the home pose; returns state, ctrl, rest z, table z."""
        d = mujoco.MjData(m)
        if m.nkey > 0:
            mujoco.mj_resetDataKeyframe(m, d, 0)
        mujoco.mj_forward(m, d)
        if m.nkey > 0:
            ctrl = d.ctrl.copy()
        else:
            lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
            ctrl = np.clip(d.actuator_length, lo, hi)  # position servos hold the home pose
        d.ctrl[:] = ctrl
        for _ in range(int(round(SETTLE_S / m.opt.timestep))):
            mujoco.mj_step(m, d)
        touching = [d.contact[i].pos[2] for i in range(d.ncon)
                    if {m.geom_bodyid[d.contact[i].geom1], m.geom_bodyid[d.contact[i].geom2]}
                    == {0, self.object_body}]
        if not touching:
            raise SimError(f"the object of {name!r} does not rest on the table after "
                           f"{SETTLE_S} s; check its start height")
        d.qvel[:] = 0.0
        d.time = 0.0
        state = np.zeros(mujoco.mj_stateSize(m, STATE_SPEC))
        mujoco.mj_getState(m, d, state, STATE_SPEC)
        return state, ctrl[self.actuator_order], float(d.qpos[self.object_qadr + 2]), float(
            np.mean(touching))
