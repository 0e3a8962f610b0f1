"""The benchmark task: pick the object off the table and hold it against an unknown push.

Episode (defaults in `TaskConfig`, revision 3 of the rules, docs/task-and-metric.md): the hand
starts palm-down above the table in its home pose; the object rests on the table, moved by a
uniform random offset in x, y (+-2 cm) and a random yaw. An external force of magnitude F
(`force_levels` levels from 0 to `force_max`: 31 to 30 N by default) and uniform random
direction acts on the object's centre of mass from `force_onset_s`, ramped in over
`force_ramp_s`, then constant in magnitude and direction to the end (`force_factor`);
onset 0 is the paper's literal reading, the full force from the first step. Episodes have a
fixed length.

Level `grasp` (benchmark v3): success is a stable hold. At the hold time (`hold_steps`: the
force's onset, or 3 s at onset 0) the object's pose relative to the palm (`palm_center`
site) is recorded as the episode's goal, the hold the hand achieved; the episode succeeds if
the object was lifted then and, at the end,

- is still lifted: its centre at least `lift_min` (3 cm) above its rest height,
- lies within `pos_tol` (2 cm) of its hold position in the palm frame,
- is turned less than `rot_tol` (0.4 rad) from its hold orientation, modulo the object's
  symmetry,

and it never left the hand on the way: an object `LEFT_HAND_DIST` from its hold that has not
touched the hand for `LEFT_HAND_S` fails there and then. Before the hold time the goal
observation is zero (identity orientation); from then on it is the hold.

Levels `reorient` and `poses` keep a goal fixed in the palm frame, the same for every
design, judged on the last state (position within `pos_tol`, rotation within `rot_tol`,
lifted): at `reorient` a point of one region (`goal_center` moved along the palm normal by
the instance's rest half-height, `instance_goal_center`, plus a uniform offset of
+-`goal_range` along each palm axis) with a uniform random orientation; at `poses` one of the
paper's named goal poses (`studio.task.poses`: horizontal, tilt45, cigarette, vertical,
cycling with the episode key, or only `pose`) with its own fixed centre
(`studio.task.pose_goals`).

Shaped training reward per control step (`reward`), all terms dimensionless:

    r =  0.5 * (1 - tanh(10 * d_reach))            reach: mean fingertip-object distance [m]
       + 1.0 * clip(lift / lift_min, 0, 1)         grasp and lift
       + 2.0 * lifted * (1 - tanh(10 * e_pos))     goal position error [m], once lifted
       + 1.0 * lifted * (1 - tanh(2 * e_rot))      goal rotation error [rad]
       + 5.0 * success_now                         success bonus, on every step it holds
       - 0.01 * |a|^2                              action size

where `lifted = clip(lift / lift_min, 0, 1)` and, at level grasp, the goal errors are those
to the hold (zero before the hold time). Changing tolerances, episode length, the force onset
or range, the goal region, an ablation or the level changes `metric_version`, which is
recorded with every score.

Level `place` (the paper's pose 6, power grasp to table): the episode starts with the object
held in the design's power grasp above the table (`studio.policies.place.held_starts`);
success, judged on the last state, is the object released (no contact with the hand),
resting on the table (touching it, slower than `PLACE_REST_SPEED`), having fallen less than
`PLACE_DROP_MAX` since the hand last touched it, and held at the start. The external force
acts only while the hand touches the object (a disturbance of the carry, not a push on the
placed object), from `PLACE_FORCE_ONSET_S` by default. Its shaped reward:

    r =  1.0 * touching * (1 - tanh(10 * lift))   lower the object while holding it
       + 2.0 * released * on_table * gentle       set down within the drop limit
       + 5.0 * success_now - 0.01 * |a|^2

Timing: control at 25 Hz (`control_dt` 0.04 s), the model's 4 ms physics step, so 10
substeps per control step with the action held; the episode length, force onset and their
measurements are in docs/task-and-metric.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.errors import SimError
from studio.model.actuation import ACTUATIONS
from studio.task.spaces import LEVELS, TaskLayout

__all__ = [
    "ABLATIONS",
    "PLACE_DROP_MAX",
    "PLACE_FORCE_ONSET_S",
    "PLACE_REST_SPEED",
    "place_reward",
    "place_terms",
    "FORCE_LEVELS",
    "FORCE_MAX_N",
    "FORCE_ONSET_S",
    "FORCE_RAMP_S",
    "GOAL_CENTER",
    "GOAL_RANGE",
    "LEFT_HAND_DIST",
    "LEFT_HAND_S",
    "METRIC_REVISION",
    "SuccessTerms",
    "TaskConfig",
    "reward",
    "success_terms",
    "task_layout",
]

METRIC_REVISION = 3
"""Revision of the task definition (objects, start, goal, force and success rules, physics
step) inside metric_version. 1: ballasted objects, goals at each design's grasp centre, force
from t = 0, 2 s episodes; 2: real object masses, one palm-frame goal region, force onset, 5 s
episodes (4 ms physics step, `studio.model.hand.TIMESTEP`: changing it bumps this); 3: at level
grasp the goal is the hold the hand achieved at the force's onset, an object that has left the
hand fails at once, and the force range reaches the grasps' limits (`FORCE_MAX_N`)."""
FORCE_MAX_N = 30.0
"""Default largest external force of the metric, `TaskConfig.force_max` [N] (benchmark v3:
chosen by measurement so that S(F) slopes for every preset, docs/task-and-metric.md; the
paper's 1 N, `studio.task.auc.F_MAX`, is the variant `--force-max 1`)."""
FORCE_LEVELS = 31
"""Default number of force levels, evenly spaced from 0 to `force_max` (benchmark v3: 1 N
apart at 30 N, so the grasps that give way at a few newtons still differ; the force sweep
bisects, so levels cost little, `studio.task.sweep`)."""
LEFT_HAND_DIST = 0.05
"""An object counts as having left the hand once it is this far from its hold [m] and..."""
LEFT_HAND_S = 0.2
"""... has not touched the hand for this long [s]: its episode fails there and then (a rule
of the metric, so stopping it early changes no outcome)."""
FORCE_ONSET_S = 3.0
"""Default time the external force switches on [s] (provisional, measured from the scripted
grasp: docs/task-and-metric.md); the same for every design and policy."""
FORCE_RAMP_S = 0.1
"""Default time the force takes to ramp in from 0 to its full magnitude after the onset [s]."""
GOAL_CENTER = None
"""Default `goal_center`: None, the per-instance centres of `studio.task.goal_region`."""
GOAL_RANGE: tuple[float, float, float] = (0.01, 0.01, 0.01)
"""Default half-widths of the uniform goal offset around an instance's goal centre [m] (ours:
+-1 cm inside the 2 cm tolerance, so a grasp that holds an object at its centre can reach
every goal, and the noise between goals stays small)."""
PLACE_FORCE_ONSET_S = 0.2
"""Level `place`: the force onset a default `force_onset_s` stands for [s]: the force acts
while the hand carries the object down (it lets go at about 2 s)."""
PLACE_DROP_MAX = 0.03
"""Level `place`: the most the object may fall after the hand's last touch [m] (the paper's
graceful placement: "within 3cm drop height")."""
PLACE_REST_SPEED = 0.05
"""Level `place`: the object counts as resting below this speed [m/s]."""
ABLATIONS: tuple[str, ...] = ("thumb",)
"""Diagnostic ablations of the hand: `thumb` turns off the thumb's collisions."""


@dataclass(frozen=True)
class TaskConfig:
    """Task level, actuation, timing, tolerances and randomization of the benchmark task."""

    level: str = "grasp"
    """`grasp` (hold the object where the hand holds it at the force's onset), `reorient`
    (goal position and a random rotation), `poses` (goal position and one of the named
    poses) or `place` (set a held object down on the table; the default force onset is
    then `PLACE_FORCE_ONSET_S`)."""
    pose: str | None = None
    """Level `poses` only: every episode takes this pose (`studio.task.poses.POSES`); None
    (the default) cycles through all four."""
    actuation: str = "joint"
    """Hand actuation of the policy: `joint` (16 servos) or `tendon` (12 actuators)."""
    control_dt: float = 0.04
    """Control period: one policy action per this many seconds [s] (25 Hz)."""
    episode_s: float = 5.0
    """Episode length [s]; success is judged at its end. Long enough for the scripted grasp's
    natural timeline (grasp and lift done by 2.5 s) and 2 s of holding under the force."""
    pos_tol: float = 0.02
    """Position tolerance of the object centre to the goal, in the palm frame [m]."""
    rot_tol: float = 0.4
    """Rotation tolerance, symmetry-aware: to the hold (level grasp), to the goal (reorient,
    poses) [rad]."""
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
    force_onset_s: float = FORCE_ONSET_S
    """Time into the episode at which the external force switches on [s]; 0 is the paper's
    literal reading: the full force from the first step, the object resting on the table."""
    force_ramp_s: float = FORCE_RAMP_S
    """Time the force ramps in linearly after the onset [s]; unused at onset 0."""
    force_max: float = FORCE_MAX_N
    """Largest external force of the metric [N]: the force grid runs from 0 to it
    (`studio.task.auc.force_grid`); the paper's 1 N is a variant."""
    force_levels: int = FORCE_LEVELS
    """Force levels of the metric, evenly spaced over [0, force_max] (at least 2)."""
    goal_center: tuple[float, float, float] | None = GOAL_CENTER
    """Centre of the goal region in the palm frame [m] (+x toward the index side, +y toward
    the fingers, +z out of the palm face). None (the default): each instance's centre from
    `studio.task.goal_region.GOAL_CENTERS`; a point: that point moved along the palm normal by
    each instance's rest half-height, for every instance (a variant)."""
    goal_range: tuple[float, float, float] = GOAL_RANGE
    """Half-widths of the uniform goal offset from the instance's goal centre, palm x, y, z
    [m]."""
    ablate: tuple[str, ...] = ()
    """Diagnostic ablations (`ABLATIONS`): `thumb` turns off the thumb's collisions."""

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
        if not (isinstance(self.force_onset_s, (int, float)) and math.isfinite(
                self.force_onset_s) and 0 <= self.force_onset_s < self.episode_s):
            raise SimError(f"task force_onset_s = {self.force_onset_s!r}; must lie in "
                           f"[0, episode_s = {self.episode_s:g}) s")
        if not (isinstance(self.force_ramp_s, (int, float)) and math.isfinite(
                self.force_ramp_s) and self.force_ramp_s >= 0):
            raise SimError(f"task force_ramp_s = {self.force_ramp_s!r}; must be >= 0 s")
        if isinstance(self.force_max, bool) or not (
                isinstance(self.force_max, (int, float)) and math.isfinite(self.force_max)
                and 0 < self.force_max <= 1000):
            raise SimError(f"task force_max = {self.force_max!r}; must be a force in (0, 1000] N")
        if isinstance(self.force_levels, bool) or not isinstance(self.force_levels, int) or \
                not 2 <= self.force_levels <= 1001:
            raise SimError(f"task force_levels = {self.force_levels!r}; must be an integer in "
                           "[2, 1001]")
        if len(self.goal_range) != 3 or any(not (math.isfinite(v) and v >= 0)
                                            for v in self.goal_range):
            raise SimError(f"task goal_range = {self.goal_range!r}; needs three half-widths "
                           ">= 0 [m]")
        if self.goal_center is not None and (len(self.goal_center) != 3 or not all(
                math.isfinite(v) for v in self.goal_center)):
            raise SimError(f"task goal_center = {self.goal_center!r}; needs three finite "
                           "coordinates in the palm frame [m]")
        if self.level == "place" and self.force_onset_s == FORCE_ONSET_S:
            object.__setattr__(self, "force_onset_s", PLACE_FORCE_ONSET_S)
        if self.pose is not None:
            from studio.task.poses import pose_index

            if self.level != "poses":
                raise SimError(f"task pose {self.pose!r} needs level 'poses' (the level is "
                               f"{self.level!r})")
            pose_index(self.pose)
        for name in self.ablate:
            if name not in ABLATIONS:
                raise SimError(f"ablation {name!r} is unknown; allowed: {', '.join(ABLATIONS)}")
        if self.episode_s < self.control_dt:
            raise SimError(f"episode_s = {self.episode_s} s is shorter than one control step "
                           f"({self.control_dt} s)")

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return max(1, int(round(self.episode_s / self.control_dt)))

    def force_factor(self, step: np.ndarray) -> np.ndarray:
        """Fraction of the full force during control step `step` (0 = the first) [N rows].

        At onset 0 it is 1 throughout; otherwise the ramp is sampled at each step's midpoint:
        0 before the onset, (t_mid - onset) / ramp during the ramp, 1 after it. With the
        defaults (onset 3 s, ramp 0.1 s, 0.04 s steps) the steps from 3.00, 3.04 and 3.08 s
        get 0.2, 0.6 and 1.
        """
        step = np.asarray(step, dtype=float)
        if self.force_onset_s <= 0.0:
            return np.ones_like(step)
        mid = (step + 0.5) * self.control_dt
        if self.force_ramp_s <= 0.0:
            return (mid >= self.force_onset_s).astype(float)
        return np.clip((mid - self.force_onset_s) / self.force_ramp_s, 0.0, 1.0)

    @property
    def force_free_steps(self) -> int:
        """Leading control steps whose force factor is exactly 0: the part of an episode that
        is the same at every force level (0 at onset 0; 75 of 125 with the defaults)."""
        factor = self.force_factor(np.arange(self.episode_steps))
        felt = np.flatnonzero(factor != 0.0)
        return int(felt[0]) if felt.size else self.episode_steps

    @property
    def hold_steps(self) -> int:
        """Level grasp: control steps after which the hold is recorded (the episode's goal
        from then on): the force's onset (`force_free_steps`, 75 with the defaults), or
        `FORCE_ONSET_S` at onset 0, where the force acts from the first step."""
        n = (self.force_free_steps if self.force_onset_s > 0
             else int(round(FORCE_ONSET_S / self.control_dt)))
        return max(1, min(n, self.episode_steps - 1))

    @property
    def metric_version(self) -> str:
        """Names the task rules a score was measured under, e.g.
        `grasp-v3:hold,pos0.02,rot0.4,lift0.03,ep5s,onset3s,ramp0.1s,F30N/31`; at level
        reorient a goal region other than the default adds `,goal...`; an ablation adds
        `,ablate-thumb`, a single pose `,pose-NAME`."""
        force = f",onset{self.force_onset_s:g}s"
        if self.force_onset_s > 0:
            force += f",ramp{self.force_ramp_s:g}s"
        force += f",F{self.force_max:g}N/{self.force_levels}"
        goal = ""
        if self.level == "grasp":
            goal = ""
        elif self.goal_center is not None or tuple(self.goal_range) != GOAL_RANGE:
            c = ("table" if self.goal_center is None
                 else "/".join(f"{1e3 * v:g}" for v in self.goal_center))
            r = "/".join(f"{1e3 * v:g}" for v in self.goal_range)
            goal = f",goal{c}+-{r}mm"
        ablate = "".join(f",ablate-{a}" for a in sorted(self.ablate))
        if self.level == "place":
            return (f"place-v{METRIC_REVISION}:drop{PLACE_DROP_MAX:g},"
                    f"rest{PLACE_REST_SPEED:g},ep{self.episode_s:g}s{force}{ablate}")
        pose = f",pose-{self.pose}" if self.pose is not None else ""
        hold = "hold," if self.level == "grasp" else ""
        return (f"{self.level}-v{METRIC_REVISION}:{hold}pos{self.pos_tol:g},rot{self.rot_tol:g},"
                f"lift{self.lift_min:g},ep{self.episode_s:g}s{force}{goal}{ablate}{pose}")

    def instance_goal_center(self, key: str, rest_height: float,
                             pose: str | None = None) -> np.ndarray:
        """Goal centre of instance `key` in the palm frame [m], (3,): its entry of
        `GOAL_CENTERS` (at level `poses`, of `POSE_CENTERS` for `pose`), or `goal_center`
        moved along the palm normal (+z) by the instance's rest half-height [m]. It depends
        on the object (and pose) only, never on the design."""
        if self.goal_center is None and pose is not None:
            from studio.task.pose_goals import POSE_CENTERS

            return np.asarray(POSE_CENTERS[(key, pose)], dtype=float)
        if self.goal_center is None:
            from studio.task.goal_region import GOAL_CENTERS

            return np.asarray(GOAL_CENTERS[key], dtype=float)
        return np.asarray(self.goal_center, dtype=float) + np.array([0.0, 0.0, rest_height])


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
    """Object centre to goal distance in the palm frame [m] (level grasp: to the hold; 0
    before the hold time)."""
    rot_err: np.ndarray
    """Symmetry-aware rotation error [rad] (level grasp: to the hold)."""
    lift: np.ndarray
    """Object centre height above its rest height [m]."""
    success: np.ndarray
    """All tolerances met (bool)."""


def success_terms(config: TaskConfig, pos_err: np.ndarray, rot_err: np.ndarray,
                  lift: np.ndarray, valid: np.ndarray | None = None) -> SuccessTerms:
    """Apply the tolerances of `config` to errors [N]; rows where `valid` [N] is false (level
    grasp: not lifted at the hold time, or left the hand) fail whatever their errors."""
    ok = (pos_err < config.pos_tol) & (lift >= config.lift_min) & (rot_err < config.rot_tol)
    if valid is not None:
        ok &= valid
    return SuccessTerms(pos_err, rot_err, lift, ok)


def reward(config: TaskConfig, terms: SuccessTerms, reach_dist: np.ndarray,
           action: np.ndarray) -> np.ndarray:
    """Shaped reward of the module docstring, [N]; `reach_dist` [N] [m], `action` [N, A]."""
    lifted = np.clip(terms.lift / config.lift_min, 0.0, 1.0)
    r = 0.5 * (1.0 - np.tanh(10.0 * reach_dist))
    r += lifted
    r += 2.0 * lifted * (1.0 - np.tanh(10.0 * terms.pos_err))
    r += lifted * (1.0 - np.tanh(2.0 * terms.rot_err))
    r += 5.0 * terms.success
    r -= 0.01 * np.sum(np.square(action), axis=-1)
    return r


def place_terms(held_start: np.ndarray, touching: np.ndarray, on_table: np.ndarray,
                speed: np.ndarray, drop: np.ndarray, lift: np.ndarray) -> SuccessTerms:
    """Success terms of level `place` for a batch, each [N]: `pos_err` carries the drop
    since the hand's last touch [m], `lift` the object's height over its rest [m]."""
    ok = (held_start & ~touching & on_table & (speed < PLACE_REST_SPEED)
          & (drop < PLACE_DROP_MAX))
    return SuccessTerms(drop, np.zeros_like(drop), lift, ok)


def place_reward(terms: SuccessTerms, touching: np.ndarray, on_table: np.ndarray,
                 action: np.ndarray) -> np.ndarray:
    """Shaped reward of level `place` (module docstring), [N]."""
    lift = np.maximum(terms.lift, 0.0)
    gentle = terms.pos_err < PLACE_DROP_MAX
    r = touching * (1.0 - np.tanh(10.0 * lift))
    r += 2.0 * (~touching & on_table & gentle)
    r += 5.0 * terms.success
    r -= 0.01 * np.sum(np.square(action), axis=-1)
    return r
