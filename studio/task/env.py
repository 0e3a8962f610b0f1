"""TaskEnv: N episodes of the benchmark task stepped together (observations, actions, success).

Observation blocks (all in the palm frame of the `palm_center` site unless noted; the order
and sizes are `Task.layout.obs`):

    finger_qpos [16], finger_qvel [16]  hand joints, FINGER_JOINTS order [rad, rad/s]
    mount_qpos [6], mount_qvel [6]      mount joints (the arm), world frame [m, rad, /s]
    mount_target [6]                    the mount's position targets (actions move them)
    object_pos [3], object_quat [4]     object pose (quat w >= 0) [m]
    object_linvel [3]                   object velocity relative to the palm [m/s]
    goal_pos [3], goal_quat [4]         goal pose; goal_quat is identity at level grasp, the
                                        named pose's orientation at level poses
    tip_pos [12]                        fingertip sites, FINGERS order [m]
    object_id [n_objects]               one-hot instance, `Task.objects` order
    time [1]                            elapsed fraction of the episode, 0..1

Actions lie in [-1, 1] (clipped): the first block moves the mount's position targets by
`a * mount_speed * control_dt` (slides) or `a * mount_turn_rate * control_dt` (hinges), within
the ctrlrange; the second sets the hand's actuator targets absolutely, -1..1 onto ctrlrange.
Episodes are deterministic functions of `(seed, key, episode number)`, so rows that share a
key (the same goal at several force levels) share start pose, goal and force direction.
Nothing drawn depends on the design: the start offset and yaw, the goal offset (around a
goal centre fixed in the palm frame per object instance, `Task.goal_center`), the goal
rotation and the force direction come from that generator in a fixed order, so every design
sees the same episodes at a seed (paired evaluation). The force is scaled per control step
by `TaskConfig.force_factor` (onset and ramp).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from studio.design import HandDesign
from studio.errors import SimError
from studio.task.backend import BatchedSim
from studio.task.definition import (
    LEFT_HAND_DIST,
    LEFT_HAND_S,
    SuccessTerms,
    TaskConfig,
    place_reward,
    place_terms,
    reward,
    success_terms,
    task_layout,
)
from studio.task.instances import SceneModels, all_instance_names, benchmark_instances
from studio.task.poses import PoseSymmetry, episode_pose
from studio.task.rotations import (
    quat_from_axis_angle,
    quat_mul,
    random_quat,
    random_unit_vectors,
    symmetric_rotation_error,
)

__all__ = ["PlaceStarts", "StepResult", "Task", "TaskEnv"]


class Task:
    """The task definition for one hand: config, compiled scenes, one-hot order and layout."""

    def __init__(self, scene: SceneModels, config: TaskConfig | None = None,
                 objects: tuple[str, ...] | None = None,
                 design: HandDesign | None = None) -> None:
        self.config = config or TaskConfig()
        self.design = design
        """The hand design the scenes were built from (None for hand-made scenes)."""
        self.scene = scene
        self.objects = tuple(objects) if objects is not None else scene.names
        missing = [n for n in scene.names if n not in self.objects]
        if missing:
            raise SimError(f"instance {missing[0]!r} is not in the one-hot object order")
        self.onehot_index = np.array([self.objects.index(n) for n in scene.names], dtype=int)
        want = tuple(sorted(set(self.config.ablate)))
        for inst in scene.instances:
            if tuple(inst.ablate) != want:
                raise SimError(f"the task config ablates {list(want)} but the scene of "
                               f"{inst.name!r} was built with {list(inst.ablate)}; build the "
                               "task with studio.policies.place.task_for")
        self.goal_center = np.array([self.config.instance_goal_center(i.name, i.rest_height)
                                     for i in scene.instances])
        """Goal centre of each instance in the palm frame [m], [n_instances, 3]: the config's
        `goal_center` moved along the palm normal by the instance's rest half-height; the
        same for every design."""
        self.pose_center = np.zeros((len(scene.instances), 0, 3))
        """Level `poses`: goal centre of each instance in each pose [m], [n_instances, 4, 3]."""
        self.pose_quat = np.zeros((len(scene.instances), 0, 4))
        """Level `poses`: goal orientation of each instance in each pose, [n_instances, 4, 4]."""
        self.pose_symmetry: list[PoseSymmetry] = []
        """Level `poses`: each instance's `PoseSymmetry`."""
        if self.config.level == "poses":
            from studio.task.poses import POSES, pose_quat, pose_symmetry

            self.pose_center = np.array([[self.config.instance_goal_center(
                i.name, i.rest_height, p) for p in POSES] for i in scene.instances])
            self.pose_quat = np.array([[pose_quat(i.object or i.name, p) for p in POSES]
                                       for i in scene.instances])
            self.pose_symmetry = [pose_symmetry(i.object or i.name, i.symmetries)
                                  for i in scene.instances]
        self.place: PlaceStarts | None = None
        """Level `place`: the held start of each instance (`set_place_starts`)."""
        self.layout = task_layout(self.config, scene.n_mount_act, scene.actuators, self.objects)
        dt = scene.models[0].opt.timestep
        self.nstep = max(1, int(round(self.config.control_dt / dt)))
        """Physics substeps per control step."""

    @classmethod
    def for_design(cls, design: HandDesign, config: TaskConfig | None = None, *,
                   objects: Sequence[str] | None = None,
                   scales: Sequence[float] | None = None) -> Task:
        """The benchmark task of a hand: all 18 instances, or those of `objects` x `scales`;
        at level place without its held starts. Build tasks with
        `studio.policies.place.task_for`, which calls this and adds them: the one factory of
        a task of any level (the starts need the scripted grasp, a layer above)."""
        config = config or TaskConfig()
        instances = benchmark_instances(design, config.actuation, objects, scales,
                                        config.ablate)
        if not instances:
            raise SimError("no object instance matches the requested objects and scales")
        scene = SceneModels(instances)
        return cls(scene, config, all_instance_names(), design)

    def pose_table(self) -> np.ndarray:
        """Level `poses`: goal orientation of each one-hot object in each pose, [n_objects,
        4, 4] (identity for a one-hot object this task's scene lacks): what an observed
        `goal_quat` is compared with (`studio.task.poses.observed_pose`)."""
        table = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (len(self.objects), 4, 1))
        if self.pose_quat.shape[1] == 4:
            table[self.onehot_index] = self.pose_quat
        return table

    def set_place_starts(self, starts: PlaceStarts) -> None:
        """Level `place`: the held start states (`studio.policies.place.held_starts`)."""
        n = len(self.scene.instances)
        if starts.state.shape[0] != n or starts.ctrl.shape[0] != n or starts.held.size != n:
            raise SimError(f"place starts for {starts.state.shape[0]} instances; the task has {n}")
        self.place = starts

    def hold_action(self) -> np.ndarray:
        """The action that keeps the hand in its start pose, [act_dim]."""
        lo, hi = self.scene.ctrlrange[:, 0], self.scene.ctrlrange[:, 1]
        a = 2.0 * (self.scene.initial_ctrl[0] - lo) / (hi - lo) - 1.0
        a[: self.scene.n_mount_act] = 0.0
        return np.clip(a, -1.0, 1.0)


@dataclass(frozen=True)
class PlaceStarts:
    """Level `place`: where each instance's episodes start, the object held above the table."""

    state: np.ndarray
    """Full physics state (`STATE_SPEC`) of each instance, [n_instances, S]."""
    ctrl: np.ndarray
    """Actuator targets in action order at the start, [n_instances, nu]."""
    held: np.ndarray
    """The hand holds the object off the table at the start (bool), [n_instances]; an
    instance it does not hold fails every episode."""
    grasp: tuple[str, ...] = ()
    """The grasp that picked each instance up (a `GraspPose.label`)."""
    lift: np.ndarray | None = None
    """The object's centre above its rest height at the start [m], [n_instances]."""


@dataclass(frozen=True)
class StepResult:
    """What one control step of a TaskEnv returns."""

    obs: np.ndarray
    """Observations after the step, [N, obs_dim]; for rows that ended, of their next episode."""
    reward: np.ndarray
    """Shaped reward (task.py), [N]."""
    done: np.ndarray
    """Rows whose episode ended at this step (bool), [N]."""
    success: np.ndarray
    """Success test on the state after this step (bool), [N]; the score is its value at done."""


class TaskEnv:
    """`N` simulations of `task`, row `i` on instance `instance[i]` under force `force[i]`."""

    def __init__(self, task: Task, instance: np.ndarray, force: np.ndarray | float = 0.0, *,
                 seed: int = 0, keys: np.ndarray | None = None, nthread: int | None = None,
                 auto_reset: bool = True, poses: np.ndarray | None = None) -> None:
        self.task, self.config, self.scene = task, task.config, task.scene
        self.instance = np.asarray(instance, dtype=int)  # (N,) index into scene
        n = self.instance.size
        self.row_pose: np.ndarray | None = None
        """Level `poses`: a fixed goal pose per row (`POSES` index; a training's rows per
        instance and pose), else None: each episode's pose comes from its key."""
        if poses is not None:
            row_pose = np.asarray(poses, dtype=int)
            if self.config.level != "poses" or self.config.pose is not None:
                raise SimError("rows with fixed goal poses need level 'poses' with no single "
                               "--pose")
            if row_pose.shape != (n,) or np.any(row_pose < 0) or np.any(row_pose > 3):
                raise SimError(f"row poses: need {n} pose indices in 0..3, got shape "
                               f"{row_pose.shape}")
            self.row_pose = row_pose
        self.force = np.broadcast_to(np.asarray(force, dtype=float), (n,)).copy()  # (N,) [N]
        if np.any(self.force < 0) or not np.all(np.isfinite(self.force)):
            raise SimError("external force magnitudes must be finite and >= 0 N")
        self.keys = np.arange(n) if keys is None else np.asarray(keys, dtype=int)
        self.seed, self.auto_reset = int(seed), auto_reset
        self.sim = BatchedSim(self.scene.models, self.instance, task.nstep, nthread)
        s = self.scene
        self._onehot = np.eye(len(task.objects))[task.onehot_index[self.instance]]
        self._rate = np.where(s.mount_is_slide, self.config.mount_speed,
                              self.config.mount_turn_rate) * self.config.control_dt
        self._lo, self._hi = s.ctrlrange[:, 0], s.ctrlrange[:, 1]
        self.ctrl = np.zeros((n, len(s.actuators)))  # action order
        self._sim_ctrl = np.zeros((n, len(s.actuators)))  # model order
        self._xfrc = np.zeros((n, self.sim.nbody, 6))
        self.goal_pos, self.goal_quat = np.zeros((n, 3)), np.tile([1.0, 0, 0, 0], (n, 1))
        self.pose = np.full(n, -1, dtype=int)
        """Level `poses`: each row's goal pose this episode (`POSES` index); -1 otherwise."""
        self._place = self.config.level == "place"
        if self._place and task.place is None:
            raise SimError("level place needs the held starts of the task: build it with "
                           "studio.policies.place.task_for")
        self.touching = np.zeros(n, dtype=bool)
        """Level `place`: the hand touches the object (after the last step)."""
        self.held_z = np.zeros(n)
        """Level `place`: the object's height when the hand last touched it [m]."""
        self._init_hold(n)
        self.t = np.zeros(n, dtype=int)  # control steps into the episode
        self.episode = np.full(n, -1, dtype=int)
        self.diverged = np.zeros(n, dtype=bool)
        """Rows whose physics blew up (non-finite state) this episode; they never succeed."""
        self._scratch = [mujoco.MjData(m) for m in s.models]
        self._dt = float(s.models[0].opt.timestep)
        self._adr = {k: v for k, v in s.sensor_adr.items()}
        self.reset()

    def _init_hold(self, n: int) -> None:
        """Level grasp's per-row hold state (`_track_hold`), for `n` rows."""
        self._hold = self.config.level == "grasp"
        self.hold_pos = np.zeros((n, 3))
        """Level grasp: the object's position in the palm frame at the hold time [m]."""
        self.hold_quat = np.tile([1.0, 0, 0, 0], (n, 1))
        """Level grasp: the object's orientation in the palm frame at the hold time."""
        self.held = np.zeros(n, dtype=bool)
        """Level grasp: the object was lifted at the hold time (False before it)."""
        self.left_at = np.full(n, -1, dtype=int)
        """Level grasp: the control step after which the object had left the hand (-1: it
        has not): `LEFT_HAND_DIST` from its hold, untouched for `LEFT_HAND_S`."""
        self._untouched = np.zeros(n, dtype=int)  # control steps since the hand last touched
        self._left_steps = max(1, int(round(LEFT_HAND_S / self.config.control_dt)))

    @property
    def size(self) -> int:
        return int(self.instance.size)

    # ---- episodes ------------------------------------------------------------------------
    def reset(self, rows: np.ndarray | None = None) -> np.ndarray:
        """Start the next episode of `rows` (all if None); returns all observations."""
        rows = np.arange(self.size) if rows is None else np.asarray(rows, dtype=int)
        c, s = self.config, self.scene
        qo = s.offsets["qpos"] + s.object_qadr
        for r in rows.tolist():
            self.episode[r] += 1
            rng = np.random.default_rng([self.seed, int(self.keys[r]), int(self.episode[r])])
            k = int(self.instance[r])
            dx, dy = rng.uniform(-c.object_xy_range, c.object_xy_range, 2)
            yaw = rng.uniform(-c.object_yaw_range, c.object_yaw_range)
            place = self.task.place
            if self._place and place is not None:  # held: the start offset, yaw do not apply
                state = place.state[k].copy()
            else:
                state = s.initial_state[k].copy()
                state[qo] += dx
                state[qo + 1] += dy
                state[qo + 3: qo + 7] = quat_mul(
                    quat_from_axis_angle(np.array([0, 0, 1.0]), yaw), state[qo + 3: qo + 7])
            span = np.asarray(c.goal_range)
            offset = rng.uniform(-span, span)
            goal_q = random_quat(rng, 1)[0]  # drawn at every level: the force stays paired
            if c.level == "poses":
                p = (int(self.row_pose[r]) if self.row_pose is not None
                     else episode_pose(int(self.keys[r]), int(self.episode[r]), c.pose))
                self.pose[r] = p
                self.goal_pos[r] = self.task.pose_center[k, p] + offset
                self.goal_quat[r] = self.task.pose_quat[k, p]
            elif c.level == "grasp":  # no goal until the hold time (`_record_hold`)
                self.goal_pos[r] = 0.0
                self.goal_quat[r] = [1.0, 0, 0, 0]
            else:
                self.goal_pos[r] = self.task.goal_center[k] + offset
                self.goal_quat[r] = goal_q if c.level == "reorient" else [1.0, 0, 0, 0]
            self._xfrc[r] = 0.0
            self._xfrc[r, s.object_body, :3] = self.force[r] * random_unit_vectors(rng, 1)[0]
            self.sim.state[r, : state.size] = state
            self.ctrl[r] = (place.ctrl[k] if self._place and place is not None
                            else s.initial_ctrl[k])
            self.t[r] = 0
            self.diverged[r] = False
            self.held[r] = False
            self.left_at[r] = -1
            self._untouched[r] = 0
            self.hold_pos[r] = 0.0
            self.hold_quat[r] = [1.0, 0, 0, 0]
            self._forward(r, k, state)
            if self._place:
                self.touching[r] = self._sens("task_object_hand", 1)[r, 0] > 0
                self.held_z[r] = state[qo + 2]
        return self.observe()

    def continue_from(self, other: TaskEnv, src: np.ndarray) -> np.ndarray:
        """Make every row `r` carry on from row `src[r]` of `other` mid-episode: its physics
        state, sensors, targets, clock and flags; returns all observations.

        Each row keeps its own episode draws (goal, force magnitude and direction), which must
        equal the source row's apart from the magnitude: `other` ran the same episodes (same
        seed, instances, keys and episode numbers), only under forces that were still zero
        (`TaskConfig.force_factor`). `evaluate` runs the steps every force level shares
        once per goal this way."""
        src = np.asarray(src, dtype=int)
        if src.shape != (self.size,) or src.size == 0 or src.min() < 0 \
                or src.max() >= other.size:
            raise SimError(f"continue_from: need {self.size} source rows in 0..{other.size - 1}")
        same = (np.array_equal(self.instance, other.instance[src])
                and np.array_equal(self.keys, other.keys[src])
                and np.array_equal(self.episode, other.episode[src])
                and self.seed == other.seed and self.config == other.config
                and (self._hold or (np.array_equal(self.goal_pos, other.goal_pos[src])
                                    and np.array_equal(self.goal_quat, other.goal_quat[src]))))
        if not same:
            raise SimError("continue_from: the source rows ran other episodes (instances, "
                           "keys, seed, config or goals differ)")
        if int(other.t[src].max()) > self.config.force_free_steps:
            raise SimError(f"continue_from: the source rows ran {int(other.t[src].max())} "
                           f"steps, past the {self.config.force_free_steps} before the force")
        self.sim.state[:] = other.sim.state[src]
        self.sim.sensordata[:] = other.sim.sensordata[src]
        self.ctrl[:] = other.ctrl[src]
        self.t[:] = other.t[src]
        self._copy_rows(other, src)
        return self.observe()

    def take(self, rows: np.ndarray) -> TaskEnv:
        """A new env of `rows` of this one, each carrying on mid-episode exactly where it is
        (physics, sensors, targets, clock, hold and flags): `evaluate` drops the rows whose
        outcome is settled this way. Close it when done; this env stays as it is."""
        rows = np.asarray(rows, dtype=int)
        out = TaskEnv(self.task, self.instance[rows], self.force[rows], seed=self.seed,
                      keys=self.keys[rows], nthread=self.sim.nthread,
                      auto_reset=self.auto_reset,
                      poses=None if self.row_pose is None else self.row_pose[rows])
        out.episode[:] = self.episode[rows]
        out.goal_pos[:], out.goal_quat[:] = self.goal_pos[rows], self.goal_quat[rows]
        out.pose[:] = self.pose[rows]
        out._xfrc[:] = self._xfrc[rows]
        out.sim.state[:] = self.sim.state[rows]
        out.sim.sensordata[:] = self.sim.sensordata[rows]
        out.ctrl[:] = self.ctrl[rows]
        out.t[:] = self.t[rows]
        out._copy_rows(self, rows)
        return out

    def _copy_rows(self, other: TaskEnv, src: np.ndarray) -> None:
        """Flags and hold state of rows `src` of `other` (`continue_from`, `take`)."""
        self.diverged[:] = other.diverged[src]
        self.touching[:] = other.touching[src]
        self.held_z[:] = other.held_z[src]
        self.hold_pos[:], self.hold_quat[:] = other.hold_pos[src], other.hold_quat[src]
        self.held[:], self.left_at[:] = other.held[src], other.left_at[src]
        self._untouched[:] = other._untouched[src]
        if self._hold:
            self.goal_pos[:], self.goal_quat[:] = other.goal_pos[src], other.goal_quat[src]

    def _forward(self, r: int, k: int, state: np.ndarray) -> None:
        """Fill the sensor row of a freshly reset simulation (rollout fills it afterwards)."""
        m, d = self.scene.models[k], self._scratch[k]
        mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(m, d)
        self.sim.sensordata[r, : m.nsensordata] = d.sensordata

    # ---- observation ---------------------------------------------------------------------
    def _sens(self, name: str, size: int) -> np.ndarray:
        a = self._adr[name]
        return self.sim.sensordata[:, a: a + size]

    def tips(self) -> np.ndarray:
        """Fingertip positions in the palm frame, [N, 4, 3] [m]."""
        a = self._adr["task_index_tip"]
        return self.sim.sensordata[:, a: a + 12].reshape(-1, 4, 3)

    def observe(self) -> np.ndarray:
        """Observation of every row, [N, obs_dim] (module docstring)."""
        s, st = self.scene, self.sim.state
        qp, qv = s.offsets["qpos"], s.offsets["qvel"]
        quat = self._sens("task_object_quat", 4)
        quat = quat * np.where(quat[:, :1] < 0, -1.0, 1.0)
        a = self._adr["task_index_tip"]
        return np.concatenate([
            st[:, qp + s.finger_qadr], st[:, qv + s.finger_vadr],
            st[:, qp + s.mount_qadr], st[:, qv + s.mount_vadr], self.ctrl[:, : s.n_mount_act],
            self._sens("task_object_pos", 3), quat, self._sens("task_object_linvel", 3),
            self.goal_pos, self.goal_quat, self.sim.sensordata[:, a: a + 12], self._onehot,
            (self.t / self.config.episode_steps)[:, None],
        ], axis=1)

    # ---- stepping ------------------------------------------------------------------------
    def apply_action(self, action: np.ndarray) -> np.ndarray:
        """Map actions [N, act_dim] in [-1, 1] onto targets (module docstring); returns them."""
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        if a.shape != self.ctrl.shape:
            raise SimError(f"action has shape {a.shape}; the task expects {self.ctrl.shape}")
        nm = self.scene.n_mount_act
        mount = self.ctrl[:, :nm] + a[:, :nm] * self._rate
        self.ctrl[:, :nm] = np.clip(mount, self._lo[:nm], self._hi[:nm])
        lo, hi = self._lo[nm:], self._hi[nm:]
        self.ctrl[:, nm:] = lo + 0.5 * (a[:, nm:] + 1.0) * (hi - lo)
        return a

    def push_object(self, force: np.ndarray, torque: np.ndarray | None = None) -> None:
        """Replace the external force on every row's object by `force` [N] (world frame, at
        its centre of mass) and `torque` [N m], each [N, 3] or (3,) for all rows, until the
        row's next reset draws the episode's force again; the config's `force_factor`
        scales it like the episode's force."""
        f = np.broadcast_to(np.asarray(force, dtype=float), (self.size, 3))
        t = np.zeros((self.size, 3)) if torque is None else np.broadcast_to(
            np.asarray(torque, dtype=float), (self.size, 3))
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(t))):
            raise SimError("a push on the object needs a finite force and torque")
        body = self.scene.object_body
        self._xfrc[:, body, :3] = f
        self._xfrc[:, body, 3:] = t

    def object_wrench(self) -> np.ndarray:
        """The external force [N] and torque [N m] on each row's object at full strength
        (before `force_factor`), world frame, [N, 6]."""
        return self._xfrc[:, self.scene.object_body].copy()

    def step(self, action: np.ndarray) -> StepResult:
        """One control step: set targets, advance physics, score, auto-reset finished rows."""
        a = self.apply_action(action)
        self._sim_ctrl[:, self.scene.actuator_order] = self.ctrl
        fk = self.config.force_factor(self.t)
        if self._place:  # the force disturbs the carry only: off once the hand lets go
            fk = fk * self.touching
        if np.all(fk == 1.0):
            self.sim.step(self._sim_ctrl, self._xfrc)
        else:
            self.sim.step(self._sim_ctrl, self._xfrc * fk[:, None, None])
        self.t += 1
        if self._hold:
            self._track_hold()
        # Rollout stops a row at its first MuJoCo warning (its clock then lags); a row whose
        # state is not finite is parked at the start. Either fails its episode.
        bad = ~np.isfinite(self.sim.state).all(axis=1)
        lag = self.sim.state[:, 0] < (self.t * self.task.nstep - 0.5) * self._dt
        self.diverged |= bad | lag
        if bad.any():
            for r in np.flatnonzero(bad).tolist():
                k = int(self.instance[r])
                self.sim.state[r] = self.scene.initial_state[k]
                self._forward(r, k, self.sim.state[r])
        if self._place:
            self.touching = self._sens("task_object_hand", 1)[:, 0] > 0
            z = self.sim.state[:, self.scene.offsets["qpos"] + self.scene.object_qadr + 2]
            self.held_z = np.where(self.touching, z, self.held_z)
        terms = self.terms()
        ok = terms.success & ~self.diverged
        if self._place:
            on_table = self._sens("task_object_table", 1)[:, 0] > 0
            rew = place_reward(terms, self.touching, on_table, a)
        else:
            obj = self._sens("task_object_pos", 3)
            reach = np.linalg.norm(self.tips() - obj[:, None, :], axis=-1).mean(axis=1)
            rew = reward(self.config, terms, reach, a)
        done = self.t >= self.config.episode_steps
        if self.auto_reset and done.any():
            obs = self.reset(np.flatnonzero(done))
        else:
            obs = self.observe()
        return StepResult(obs, rew, done, ok)

    @property
    def settled(self) -> np.ndarray:
        """Rows whose outcome is already decided, whatever happens next (bool), [N]: level
        grasp, the object was not lifted at the hold time or has left the hand since."""
        if not self._hold:
            return np.zeros(self.size, dtype=bool)
        past = self.t >= self.config.hold_steps
        return (past & ~self.held) | (self.left_at >= 0) | self.diverged

    def _track_hold(self) -> None:
        """Level grasp, after a step: record the hold of rows reaching the hold time (it
        becomes their goal) and mark objects that have left the hand."""
        s, c = self.scene, self.config
        obj = self._sens("task_object_pos", 3)
        now = np.flatnonzero(self.t == c.hold_steps)
        if now.size:
            quat = self._sens("task_object_quat", 4)[now]
            quat = quat * np.where(quat[:, :1] < 0, -1.0, 1.0)
            lift = self.sim.state[now, s.offsets["qpos"] + s.object_qadr + 2] - np.asarray(
                s.rest_z)[self.instance[now]]
            self.hold_pos[now], self.hold_quat[now] = obj[now], quat
            self.goal_pos[now], self.goal_quat[now] = obj[now], quat
            self.held[now] = lift >= c.lift_min
        touching = self._sens("task_object_hand", 1)[:, 0] > 0
        self._untouched = np.where(touching, 0, self._untouched + 1)
        far = np.linalg.norm(obj - self.hold_pos, axis=1) > LEFT_HAND_DIST
        gone = ((self.t > c.hold_steps) & self.held & (self.left_at < 0) & far
                & (self._untouched >= self._left_steps))
        self.left_at[gone] = self.t[gone]

    def terms(self) -> SuccessTerms:
        """Success terms (task.success_terms) of the current state, each [N]."""
        s = self.scene
        z = self.sim.state[:, s.offsets["qpos"] + s.object_qadr + 2]
        lift = z - np.asarray(s.rest_z)[self.instance]
        if self._place:
            place = self.task.place
            assert place is not None
            vel = self.sim.state[:, s.offsets["qvel"] + s.object_vadr:
                                 s.offsets["qvel"] + s.object_vadr + 3]
            return place_terms(place.held[self.instance], self.touching,
                               self._sens("task_object_table", 1)[:, 0] > 0,
                               np.linalg.norm(vel, axis=1), self.held_z - z, lift)
        obj = self._sens("task_object_pos", 3)
        if self._hold:  # errors to the hold, zero before the hold time
            before = self.t < self.config.hold_steps
            pos_err = np.where(before, 0.0, np.linalg.norm(obj - self.hold_pos, axis=1))
            rot_err = self._rotation_error(self.hold_quat, ~before, pose=False)
            valid = np.where(before, True, self.held) & (self.left_at < 0)
            return success_terms(self.config, pos_err, rot_err, lift, valid)
        pos_err = np.linalg.norm(obj - self.goal_pos, axis=1)
        rot_err = np.zeros(self.size)
        if self.config.level in ("poses", "reorient"):
            rot_err = self._rotation_error(self.goal_quat, np.ones(self.size, dtype=bool),
                                           pose=self.config.level == "poses")
        return success_terms(self.config, pos_err, rot_err, lift)

    def _rotation_error(self, target: np.ndarray, rows: np.ndarray, pose: bool) -> np.ndarray:
        """Symmetry-aware angle from each row's object orientation to `target` [N, 4] [rad],
        [N]: modulo the goal pose's symmetry (`pose`, level poses) or the object's; 0 where
        the object looks the same at every orientation and outside `rows` (bool [N])."""
        quat = self._sens("task_object_quat", 4)
        out = np.zeros(self.size)
        for k in np.unique(self.instance).tolist():
            sel = (self.instance == k) & rows
            if pose:
                sym = self.task.pose_symmetry[k]
                free, syms, axis = sym.free, sym.symmetries, sym.axis
            else:
                inst = self.scene.instances[k]
                free, syms, axis = inst.full_symmetry, inst.symmetries, inst.axis
            if not free and sel.any():
                out[sel] = symmetric_rotation_error(quat[sel], target[sel], syms, axis)
        return out

    def close(self) -> None:
        self.sim.close()

    def __enter__(self) -> TaskEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
