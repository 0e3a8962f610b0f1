"""Built-in controllers: HoldStill and the scripted grasp as a Policy."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from studio.design import FINGERS
from studio.errors import SimError

if TYPE_CHECKING:
    from studio.model.grasp_plan import GraspPose
    from studio.policies.scripted import TrialResult
    from studio.task.env import Task

__all__ = ["HoldStill", "ScriptedPolicy", "running_grasp"]


class HoldStill:
    """Keeps the hand where it starts: mount targets unchanged, hand at its start targets."""

    branchable = True
    """No memory: rows may branch (`studio.task.protocol.can_branch`)."""

    def __init__(self, hold_action: np.ndarray) -> None:
        self.hold_action = np.asarray(hold_action, dtype=float)  # (act_dim,)

    def branch(self, index: np.ndarray) -> None:
        """Nothing to carry: the action does not depend on the row."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.hold_action, (obs.shape[0], self.hold_action.size)).copy()


class ScriptedPolicy:
    """The scripted grasp-and-lift (`studio.policies.scripted.ScriptedGrasp`) as a Policy.

    The script is open loop from the object's start pose, so the adapter remembers each
    row's object position and yaw (world frame) from the observation whose `time` is 0 (an
    episode's first) and keeps them for the episode, with each instance's best grasp at level
    `grasp` (whose goal is the hold itself), the grasp whose hold position is nearest to that
    observation's goal at level `reorient` (`ScriptedGrasp.pick`); at level `poses`, the grasp
    the goal-pose planner chose for the observed goal pose (`scripted.pose_grasps`); at
    level `place`, the set-down of `studio.policies.place.PlaceScript`. Its timeline keeps
    its natural length, never squeezed to the episode: after its end the final targets are
    held to the episode's end (a shorter episode cuts it). Mount targets become delta actions
    from the observed `mount_target` (saturating at the task's mount speed); finger joint
    targets become absolute hand actions, the tendon mode's PIP-DIP actuator taking the sum
    of the two joint targets.
    """

    def __init__(self, task: Task, chosen: Mapping[str, str] | None = None) -> None:
        from studio.model.objects import INSTANCES
        from studio.policies.scripted import ScriptedGrasp

        if task.design is None:
            raise SimError("the scripted controller needs a task of a design "
                           "(studio.policies.place.task_for)")
        if task.objects != tuple(i.key for i in INSTANCES):
            raise SimError("the scripted controller needs the benchmark's one-hot object order")
        self.task, lay, cfg = task, task.layout, task.config
        # Its natural TIMELINE, targets held after; at level poses the goal-pose planner.
        # `chosen`: grasps chosen from episodes (`studio.learn.grasp_choice`) over the planner's.
        self.script = ScriptedGrasp.plan(task.design, level="poses" if cfg.level == "poses"
                                         else "grasp", chosen=chosen)
        self._pose_quat = None
        self._place = None
        if cfg.level == "place":
            from studio.policies.place import PlaceScript

            self._place = PlaceScript(task)
            self._start_mount = np.zeros((0, task.scene.n_mount_act))
        if cfg.level == "poses":
            from studio.task.poses import POSES, pose_quat

            self._pose_quat = np.array([[pose_quat(i.name, p) for p in POSES]
                                        for i in INSTANCES])  # (18, 4, 4)
        scene = task.scene
        self._nm = scene.n_mount_act
        self._lo, self._hi = scene.ctrlrange[:, 0], scene.ctrlrange[:, 1]
        self._rate = np.where(scene.mount_is_slide, cfg.mount_speed,
                              cfg.mount_turn_rate) * cfg.control_dt
        joints = [f"{f}_{j}" for f in FINGERS for j in ("abd", "mcp", "pip", "dip")]
        self._hand = np.zeros((len(scene.actuators) - self._nm, 16))  # (hand acts, 16)
        for i, name in enumerate(scene.actuators[self._nm:]):
            joint = name.removesuffix("_act")
            for part in (joint.replace("pipdip", "pip"), joint.replace("pipdip", "dip")):
                if part in joints:
                    self._hand[i, joints.index(part)] = 1.0
        self._sl = {n: lay.obs_slice(n) for n in ("time", "object_id", "object_pos",
                                                   "object_quat", "mount_qpos", "mount_target",
                                                   "goal_pos", "goal_quat")}
        self._model = scene.models[0]
        self._data = mujoco.MjData(self._model)
        self._site = self._model.site("palm_center").id
        self._xy = np.zeros((0, 3))
        self._yaw = np.zeros(0)
        self._rows = np.zeros(0, dtype=int)

    branchable = True
    """Its memory follows rows that branch (`branch`)."""

    def branch(self, index: np.ndarray) -> None:
        """The batch's rows become rows `index` of the current one, each keeping that row's
        start pose, yaw and grasp (and, at level `place`, its start mount targets)."""
        index = np.asarray(index, dtype=int)
        if self._xy.shape[0]:
            self._xy, self._yaw, self._rows = self._xy[index], self._yaw[index], self._rows[index]
        if self._place is not None and self._start_mount.shape[0]:
            self._start_mount = self._start_mount[index]

    def memory(self) -> tuple[np.ndarray, ...]:
        """A snapshot of every row's memory (`studio.task.protocol.snapshot`)."""
        return (self._xy.copy(), self._yaw.copy(), self._rows.copy(),
                self._start_mount.copy() if self._place is not None else np.zeros(0))

    def recall(self, memory: tuple[np.ndarray, ...]) -> None:
        """Restore a `memory` snapshot."""
        xy, yaw, rows, mount = memory
        self._xy, self._yaw, self._rows = xy.copy(), yaw.copy(), rows.copy()
        if self._place is not None:
            self._start_mount = mount.copy()

    def _capture(self, rows: np.ndarray, obs: np.ndarray) -> None:
        """World position and yaw of the object in `rows` (their episodes' first step)."""
        m, d, s = self._model, self._data, self.task.scene
        for r in rows.tolist():
            d.qpos[:] = m.qpos0
            d.qpos[s.mount_qadr] = obs[r, self._sl["mount_qpos"]]
            mujoco.mj_kinematics(m, d)
            rot = d.site_xmat[self._site].reshape(3, 3)
            self._xy[r] = d.site_xpos[self._site] + rot @ obs[r, self._sl["object_pos"]]
            q_world = np.zeros(4)
            q_palm = np.zeros(4)
            mujoco.mju_mat2Quat(q_palm, rot.ravel())
            mujoco.mju_mulQuat(q_world, q_palm, obs[r, self._sl["object_quat"]])
            x_axis = np.zeros(3)
            mujoco.mju_rotVecQuat(x_axis, np.array([1.0, 0.0, 0.0]), q_world)
            self._yaw[r] = np.arctan2(x_axis[1], x_axis[0])
        index = obs[rows, self._sl["object_id"]].argmax(axis=1)
        if self._pose_quat is not None:
            # The goal pose is the one whose orientation the observed goal_quat is (poses
            # that look alike read as their class's first, as the gate and focus read them).
            from studio.task.poses import observed_pose

            pose = observed_pose(self._pose_quat, index, obs[rows, self._sl["goal_quat"]])
            self._rows[rows] = self.script.pick(index, pose=pose)
            return
        if self.task.config.level == "grasp":  # no goal at the start: each instance's best
            self._rows[rows] = self.script.pick(index)
            return
        self._rows[rows] = self.script.pick(index, obs[rows, self._sl["goal_pos"]])

    def act(self, obs: np.ndarray) -> np.ndarray:
        n, cfg = obs.shape[0], self.task.config
        if self._xy.shape[0] != n:
            self._xy, self._yaw = np.zeros((n, 3)), np.zeros(n)
            self._rows = np.zeros(n, dtype=int)
        t = obs[:, self._sl["time"]][:, 0] * cfg.episode_s
        first = np.flatnonzero(t == 0.0)
        index = obs[:, self._sl["object_id"]].argmax(axis=1)
        if self._place is not None:
            if self._start_mount.shape[0] != n:
                self._start_mount = np.array(obs[:, self._sl["mount_target"]], copy=True)
            self._start_mount[first] = obs[first, self._sl["mount_target"]]
            mount, fingers = self._place.targets(index, self._start_mount,
                                                 t + cfg.control_dt)
        else:
            if first.size:
                self._capture(first, obs)
            mount, fingers = self.script.targets(index, self._xy, self._yaw,
                                                 t + cfg.control_dt, self._rows)
        out = np.empty((n, self._lo.size))
        nm = self._nm
        out[:, :nm] = (mount - obs[:, self._sl["mount_target"]]) / self._rate
        hand = fingers @ self._hand.T
        lo, hi = self._lo[nm:], self._hi[nm:]
        out[:, nm:] = 2.0 * (hand - lo) / (hi - lo) - 1.0
        return np.clip(out, -1.0, 1.0)

    def grasp(self, row: int = 0) -> tuple[GraspPose, TrialResult | None] | None:
        """The grasp batch row `row` runs and the planner's trial of it, once the row's
        episode has begun (its first observation seen); None before that, and at level
        `place`, which sets the object down instead."""
        if self._place is not None or row >= self._rows.shape[0]:
            return None
        r = int(self._rows[row])
        return self.script.poses[r], self.script.row_trials[r]


def running_grasp(policy: Any, row: int = 0) -> tuple[GraspPose, TrialResult | None] | None:
    """The scripted grasp under `policy` (a `ScriptedPolicy`, or a policy over one: a
    checkpoint's `.residual`, a residual's `.base`) that batch row `row` runs; None for a
    policy with no script under it."""
    for _ in range(8):
        if isinstance(policy, ScriptedPolicy):
            return policy.grasp(row)
        under = [getattr(policy, a, None) for a in ("residual", "base")]
        under = [u for u in under if hasattr(u, "act")]
        if not under:
            return None
        policy = under[0]
    return None
