"""One episode of the task played live: a single-row TaskEnv with a policy, stepped in real
time (or faster), its state drawn through a preview model. Shared by the physics preview's
player and the compare tab's two sides."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from studio.design import HandDesign
from studio.model.objects import ObjectInstance

if TYPE_CHECKING:
    from studio.model.grasp_plan import GraspPose
    from studio.policies.scripted import TrialResult
    from studio.task.definition import TaskConfig
    from studio.task.env import Task
    from studio.task.protocol import Policy

__all__ = ["EpisodeResult", "LiveEpisode"]


@dataclass(frozen=True)
class EpisodeResult:
    """How an episode ended."""

    success: bool
    """The task's success at the last step."""
    lift: float
    """Object height above its start [m]."""
    goal_error: float
    """Object centre to goal in the palm frame [m]."""
    rot_error: float = 0.0
    """Orientation error modulo the symmetry the level uses [rad] (level grasp: from the
    hold at the force's onset)."""
    left_at_s: float | None = None
    """Level grasp: when the object left the hand [s] (the episode ended there); None if it
    did not."""
    held_at_onset: bool = True
    """Level grasp: the object was lifted when the force came on (else it failed then)."""


class LiveEpisode:
    """Steps one episode of `design` on `instance` under `force` [N] with `policy_ref`: a
    reference for `studio.policies.factory.make_policy`, or a function that builds the
    policy from the task (the by-hand panel's `TeleopPolicy`). `config`: the task's rules
    (default `TaskConfig()`, the benchmark's). Construction builds everything that can fail
    (StudioError), so nothing is shown for a policy that cannot load."""

    def __init__(self, design: HandDesign, instance: ObjectInstance,
                 policy_ref: str | Callable[[Task], Policy], force: float, seed: int = 0,
                 config: TaskConfig | None = None, end_when_settled: bool = True) -> None:
        from studio.policies.factory import make_policy
        from studio.policies.place import task_for
        from studio.task.env import TaskEnv

        self.design, self.instance = design, instance
        self.end_when_settled = end_when_settled
        """End the episode as soon as the metric's rules settle it (level grasp: not lifted
        when the force came on, or left the hand); off for a person playing by hand."""
        task = task_for(design, config, objects=[instance.name], scales=[instance.scale])
        self.policy = (make_policy(policy_ref, task) if isinstance(policy_ref, str)
                       else policy_ref(task))
        self.env = TaskEnv(task, np.zeros(1, dtype=int), float(force), seed=seed, nthread=1,
                           auto_reset=False)
        self.obs = self.env.reset()
        self._budget = 0.0
        self.done = False
        self._start = self.object_pos()

    @property
    def control_dt(self) -> float:
        return float(self.env.config.control_dt)

    def reset(self, seed: int, force: float | None = None) -> None:
        """Start the next episode (the same `seed` gives the same start, goal and force
        direction on every design)."""
        if force is not None:
            self.env.force[:] = float(force)
        self.env.seed = seed
        self.obs = self.env.reset()
        self._budget, self.done = 0.0, False
        self._start = self.object_pos()

    def advance(self, dt: float) -> EpisodeResult | None:
        """Step by `dt` of episode time; the result when the episode ends on this call."""
        if self.done:
            return None
        self._budget += dt
        while self._budget >= self.control_dt:
            self._budget -= self.control_dt
            res = self.env.step(self.policy.act(self.obs))
            self.obs = res.obs
            # Level grasp: an object that left the hand (or was not held when the force came
            # on) has failed for good; the episode ends there, as the metric's do.
            if res.done[0] or (self.end_when_settled and self.env.settled[0]):
                self.done, self._budget = True, 0.0
                terms = self.env.terms()
                left = int(self.env.left_at[0])
                hold = self.env.config.level == "grasp"
                return EpisodeResult(
                    bool(res.success[0]) and not self.env.settled[0], float(terms.lift[0]),
                    float(terms.pos_err[0]), float(terms.rot_err[0]),
                    left_at_s=left * self.control_dt if left >= 0 else None,
                    held_at_onset=bool(self.env.held[0]) or not hold)
        return None

    def object_pos(self) -> np.ndarray:
        """Object position in the world [m] (3,)."""
        s = self.env.scene
        qo = s.offsets["qpos"] + s.object_qadr
        return self.env.sim.state[0, qo: qo + 3].copy()

    @property
    def lift(self) -> float:
        """Height of the object's centre above its rest height on the table [m]."""
        return float(self.env.terms().lift[0])

    def push(self, force: np.ndarray, torque: np.ndarray | None = None) -> None:
        """Push the object with `force` [N] (3,) at its centre of mass, and `torque` [N m]
        (3,), world frame, from the next step until the episode's reset."""
        self.env.push_object(force, torque)

    @property
    def object_travel(self) -> float:
        """How far the object moved since the episode started [m]."""
        return float(np.linalg.norm(self.object_pos() - self._start))

    def pose(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Set `data` (a preview model of the same scene) to the episode's state and run
        kinematics; returns the goal's world position [m] (3,)."""
        from studio.task.backend import STATE_SPEC

        size = mujoco.mj_stateSize(model, STATE_SPEC)
        mujoco.mj_setState(model, data, self.env.sim.state[0, :size], STATE_SPEC)
        mujoco.mj_kinematics(model, data)
        return self.goal_pose(model, data)[0]

    def goal_pose(self, model: mujoco.MjModel, data: mujoco.MjData
                  ) -> tuple[np.ndarray, np.ndarray]:
        """The goal's world pose in `data` (posed by `pose`): the palm-frame goal moved by the
        `palm_center` site's pose, position [m] (3,) and orientation (w, x, y, z) (4,). At
        level grasp the orientation is free, so it is the object's own (the ghost then marks
        only where the object should be)."""
        from studio.ui.goal_ghost import palm_to_world

        site = model.site("palm_center").id
        pos, quat = palm_to_world(data.site_xpos[site], data.site_xmat[site],
                                  self.env.goal_pos[0], self.env.goal_quat[0])
        if self.env.config.level == "grasp":
            quat = data.xquat[model.body("object").id].copy()
        return pos, quat

    @property
    def config(self) -> TaskConfig:
        """The task's rules."""
        return self.env.config

    @property
    def goal_pose_index(self) -> int:
        """Level poses: the episode's goal pose (index into `POSES`); -1 at other levels."""
        return int(self.env.pose[0])

    def grasp(self) -> tuple[GraspPose, TrialResult | None] | None:
        """The planner's grasp this episode runs and its trial, once the episode's first step
        is taken; None before, and for a policy with no scripted grasp under it."""
        from studio.policies.builtin import running_grasp

        return running_grasp(self.policy, 0)

    def close(self) -> None:
        self.env.close()

    def __enter__(self) -> LiveEpisode:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
