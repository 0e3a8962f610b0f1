"""The benchmark task: pick the object off the table and hold it at a goal relative to the palm.

Episode (defaults in `TaskConfig`): the hand starts palm-down above the table in its home pose;
the object rests on the table, moved by a uniform random offset in x, y (+-2 cm) and a random
yaw; the goal is in the palm frame: the instance's grasp centre (`SceneModels.grasp_center`,
where this design's planned scripted grasp holds the object: between two straight fingers
near their tips for v5) moved by a uniform offset of +-1.5 cm along each palm axis, so every
goal is within reach of a grasp the hand can make; at level `reorient` also a uniform random
orientation. An external force of magnitude F and
uniform random direction acts on the object's centre of mass for the whole episode (or from
`force_delay_s` on). Episodes have a fixed length; success is judged on the last state only:

- position error `|p_obj - p_goal|` in the palm frame < `pos_tol` (2 cm),
- rotation error modulo the object's symmetry < `rot_tol` (0.4 rad), `reorient` only,
- lift: the object's centre at least `lift_min` (3 cm) above its rest height on the table.

Shaped training reward per control step (`reward`), all terms dimensionless:

    r =  0.5 * (1 - tanh(10 * d_reach))            reach: mean fingertip-object distance [m]
       + 1.0 * clip(lift / lift_min, 0, 1)         grasp and lift
       + 2.0 * lifted * (1 - tanh(10 * e_pos))     goal position error [m], once lifted
       + 1.0 * lifted * (1 - tanh(2 * e_rot))      goal rotation error [rad], reorient only
       + 5.0 * success_now                         success bonus, on every step it holds
       - 0.01 * |a|^2                              action size

where `lifted = clip(lift / lift_min, 0, 1)`. Changing tolerances, episode length or the
level changes `metric_version`, which is recorded with every score.

Timing (defaults, chosen so that one design's full metric, 18 x 11 x 8 episodes, takes about
a quarter of a minute on 2 cores): control at 25 Hz (`control_dt` 0.04 s), the model's 4 ms
physics step, so 10 substeps per control step with the action held; episodes of 2 s (50
actions, 500 physics steps): enough to reach, close and lift, as the scripted grasp shows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.errors import SimError
from studio.model.actuation import ACTUATIONS
from studio.task.spaces import LEVELS, TaskLayout

__all__ = [
    "METRIC_REVISION",
    "SuccessTerms",
    "TaskConfig",
    "reward",
    "success_terms",
    "task_layout",
]

METRIC_REVISION = 1
"""Revision of the task definition (start, goal and success rules) inside metric_version."""


@dataclass(frozen=True)
class TaskConfig:
    """Task level, actuation, timing, tolerances and randomization of the benchmark task."""

    level: str = "grasp"
    """`grasp` (goal position, orientation free) or `reorient` (goal position and rotation)."""
    actuation: str = "joint"
    """Hand actuation of the policy: `joint` (16 servos) or `tendon` (12 actuators)."""
    control_dt: float = 0.04
    """Control period: one policy action per this many seconds [s] (25 Hz)."""
    episode_s: float = 2.0
    """Episode length [s]; success is judged at its end."""
    pos_tol: float = 0.02
    """Position tolerance of the object centre to the goal, in the palm frame [m]."""
    rot_tol: float = 0.4
    """Rotation tolerance, symmetry-aware, level `reorient` only [rad]."""
    lift_min: float = 0.03
    """Least lift of the object's centre above its rest height on the table [m]."""
    mount_speed: float = 0.5
    """Mount translation per unit action: targets move by a * mount_speed * dt [m/s]."""
    mount_turn_rate: float = 4.0
    """Mount rotation per unit action [rad/s]."""
    object_xy_range: float = 0.02
    """Half-width of the uniform start offset of the object on the table in x and y [m]."""
    object_yaw_range: float = math.pi
    """Half-width of the uniform start yaw of the object about the vertical [rad]."""
    force_delay_s: float = 0.0
    """Time into the episode at which the external force starts [s]; 0 (the paper) applies
    it for the whole episode, from the object resting on the table."""
    goal_range: tuple[float, float, float] = (0.015, 0.015, 0.015)
    """Half-widths of the uniform goal offset from the grasp centre, palm x, y, z [m]."""

    def __post_init__(self) -> None:
        if self.level not in LEVELS:
            raise SimError(f"level {self.level!r} is unknown; allowed: {', '.join(LEVELS)}")
        if self.actuation not in ACTUATIONS:
            raise SimError(f"actuation {self.actuation!r} is unknown; "
                           f"allowed: {', '.join(ACTUATIONS)}")
        for name in ("control_dt", "episode_s", "pos_tol", "rot_tol", "lift_min",
                     "mount_speed", "mount_turn_rate"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise SimError(f"task {name} = {v!r}; must be a positive number")
        if not (math.isfinite(self.force_delay_s) and 0 <= self.force_delay_s <= self.episode_s):
            raise SimError(f"task force_delay_s = {self.force_delay_s!r}; must lie in "
                           f"[0, episode_s = {self.episode_s}] s")
        if len(self.goal_range) != 3 or any(not (math.isfinite(v) and v >= 0)
                                            for v in self.goal_range):
            raise SimError(f"task goal_range = {self.goal_range!r}; needs three half-widths "
                           ">= 0 [m]")
        if self.episode_s < self.control_dt:
            raise SimError(f"episode_s = {self.episode_s} s is shorter than one control step "
                           f"({self.control_dt} s)")

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return max(1, int(round(self.episode_s / self.control_dt)))

    @property
    def force_delay_steps(self) -> int:
        """Control steps before the external force starts."""
        return int(round(self.force_delay_s / self.control_dt))

    @property
    def metric_version(self) -> str:
        """Names the task rules a score was measured under, e.g. `grasp-v1:pos0.02,...`."""
        delay = f",delay{self.force_delay_s:g}s" if self.force_delay_steps else ""
        return (f"{self.level}-v{METRIC_REVISION}:pos{self.pos_tol:g},rot{self.rot_tol:g},"
                f"lift{self.lift_min:g},ep{self.episode_s:g}s{delay}")


def task_layout(config: TaskConfig, n_mount: int, actuators: tuple[str, ...],
                objects: tuple[str, ...]) -> TaskLayout:
    """The observation and action layout of the task (see TaskEnv for each block's frame)."""
    n_hand = len(actuators) - n_mount
    obs = (
        ("finger_qpos", 16), ("finger_qvel", 16), ("mount_qpos", n_mount),
        ("mount_qvel", n_mount), ("mount_target", n_mount), ("object_pos", 3),
        ("object_quat", 4), ("object_linvel", 3),
        ("goal_pos", 3), ("goal_quat", 4), ("tip_pos", 12), ("object_id", len(objects)),
        ("time", 1),
    )
    return TaskLayout(level=config.level, action_mode=config.actuation, obs=obs,
                      act=(("mount", n_mount), ("hand", n_hand)), actuators=actuators,
                      objects=objects, mount_mode="delta")


@dataclass(frozen=True)
class SuccessTerms:
    """The parts of the success test for a batch, each [N]."""

    pos_err: np.ndarray
    """Object centre to goal distance in the palm frame [m]."""
    rot_err: np.ndarray
    """Symmetry-aware rotation error [rad]; zeros at level grasp."""
    lift: np.ndarray
    """Object centre height above its rest height [m]."""
    success: np.ndarray
    """All tolerances met (bool)."""


def success_terms(config: TaskConfig, pos_err: np.ndarray, rot_err: np.ndarray,
                  lift: np.ndarray) -> SuccessTerms:
    """Apply the tolerances of `config` to errors [N]."""
    ok = (pos_err < config.pos_tol) & (lift >= config.lift_min)
    if config.level == "reorient":
        ok &= rot_err < config.rot_tol
    else:
        rot_err = np.zeros_like(pos_err)
    return SuccessTerms(pos_err, rot_err, lift, ok)


def reward(config: TaskConfig, terms: SuccessTerms, reach_dist: np.ndarray,
           action: np.ndarray) -> np.ndarray:
    """Shaped reward of the module docstring, [N]; `reach_dist` [N] [m], `action` [N, A]."""
    lifted = np.clip(terms.lift / config.lift_min, 0.0, 1.0)
    r = 0.5 * (1.0 - np.tanh(10.0 * reach_dist))
    r += lifted
    r += 2.0 * lifted * (1.0 - np.tanh(10.0 * terms.pos_err))
    if config.level == "reorient":
        r += lifted * (1.0 - np.tanh(2.0 * terms.rot_err))
    r += 5.0 * terms.success
    r -= 0.01 * np.sum(np.square(action), axis=-1)
    return r
