"""Residual policies: a learned correction on top of the design's scripted grasp.

The scripted grasp (`studio.policies.scripted`) finds a pinch for any design but is open
loop: it reads the object's pose once at the start, so an object pushed by the external
force, or one that rolls, escapes it. Residual policy learning (Silver et al. 2018, Johannink et al.
2019) keeps the script as the base action and trains only the correction:

    a = clip(a_base(s) + scale * a_net(s), -1, 1)

`a_net` is the ActorCritic's Gaussian (training) or its mean (evaluation); it sees the whole
observation (object pose and velocity, goal, one-hot object, time), so it can follow a moving
object, squeeze harder or carry the object toward the goal. A freshly initialized network
outputs about 0, so training starts from the script's score and PPO improves on it. The
base is rebuilt from each design's own grasp plan, which is what makes a residual policy
transferable between designs. Why this design (what PPO alone reached): docs/policies.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from studio.errors import SimError

if TYPE_CHECKING:
    from studio.task.env import StepResult, Task, TaskEnv

__all__ = ["BASES", "DEFAULT_BASE", "RESIDUAL_ACTOR_GAIN", "RESIDUAL_INIT_STD", "RESIDUAL_SCALE",
           "ResidualEnv", "ResidualPolicy", "base_policy", "check_base", "chosen_grasps",
           "init_act_unit", "scale_vector"]

BASES: tuple[str, ...] = ("none", "scripted")
"""Base controllers a policy can be a residual of; `none`: the network acts alone."""
DEFAULT_BASE = "scripted"
"""Base of the experts `studio train` makes unless told otherwise."""
RESIDUAL_SCALE: dict[str, float] = {"mount": 0.25, "hand": 1.0}
"""Largest correction the network can add to the base action, by action block (actions lie in
[-1, 1]). Mount: 0.25 of the mount speed. The script servoes the mount target onto its
planned path every step (its action is plan minus target over the rate), so a mount
correction is not integrated: it offsets the target from the plan by at most 0.25 x 0.5 m/s
x 0.04 s = 5 mm and 1.1 deg of turn. Goals are in the palm frame, so moving the whole hand
cannot bring a held object to its goal anyway; that takes the fingers. Hand:
1.0, the whole joint range, so a policy can move the thumb and the fingers anywhere from the
script's start (grasp-v1's 0.1, about +-5 % of each range, could add a squeeze but never move
the thumb into another grasp). What keeps the start at the script's score is the
exploration noise, not the cap: `RESIDUAL_INIT_STD`."""
RESIDUAL_INIT_STD: dict[str, float] = {"mount": 0.03, "hand": 0.01}
"""Initial exploration noise of a residual policy, as the standard deviation of the correction
itself (after scaling), by action block; PPO then learns it per action. The scissor pinch is
force-limited (0.87 N m abduction drives, kp 3 N m/rad), so 1 deg of abduction jitter changes
the pinch by ~0.9 N against a 1.5 N object weight, and mount noise jitters the hand's target.
What each noise level costs the script is measured in docs/policies.md (residual PPO).
The actor's last layer starts at zero (`RESIDUAL_ACTOR_GAIN`), so the mean correction is
exactly 0 and training starts from the script's score."""
RESIDUAL_ACTOR_GAIN = 0.0
"""Initial gain of the actor's output layer of a residual policy: 0, the script exactly."""


def check_base(base: str) -> str:
    """`base` if it is one of BASES, else one clear error."""
    if base not in BASES:
        raise SimError(f"policy base {base!r} is unknown; allowed: {', '.join(BASES)}")
    return base


def base_policy(base: str, task: Task, grasp_choice: dict[str, Any] | None = None) -> Any:
    """The base controller `base` on `task`, or None for `none`; `grasp_choice`, a record of
    `studio.learn.grasp_choice` (its `choice`), overrides the script's grasps."""
    from studio.policies.builtin import ScriptedPolicy

    if check_base(base) != "scripted":
        return None
    return ScriptedPolicy(task, chosen=chosen_grasps(grasp_choice))


def chosen_grasps(grasp_choice: Any) -> dict[str, str] | None:
    """The {cell: candidate label} of a grasp-choice record (None for none); SimError for a
    record of another shape."""
    if grasp_choice is None:
        return None
    choice = grasp_choice.get("choice") if isinstance(grasp_choice, dict) else None
    if not isinstance(choice, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                               for k, v in choice.items()):
        raise SimError("a grasp choice record maps cells to candidate labels under 'choice'")
    return dict(choice) or None


def scale_vector(layout: Any, scale: dict[str, float] | None = None) -> np.ndarray:
    """Per-action residual scale [act_dim] of a layout from per-block scales."""
    scale = RESIDUAL_SCALE if scale is None else scale
    missing = [name for name, _ in layout.act if name not in scale]
    if missing:
        raise SimError(f"residual scale has no entry for action block {missing[0]!r}")
    return np.concatenate([np.full(k, float(scale[name])) for name, k in layout.act])


def init_act_unit(layout: Any, scale: dict[str, float] | None = None,
                  std: dict[str, float] | None = None) -> tuple[float, ...]:
    """Initial noise [act_dim] of a residual policy's Gaussian over the network's output:
    RESIDUAL_INIT_STD / RESIDUAL_SCALE per action, so the correction's noise is
    `RESIDUAL_INIT_STD` whatever the cap. The trainer makes it the network's output unit
    (`ActorCritic`'s act_unit) with a log std of 0; the network-alone policy keeps unit 1
    and PPOConfig's log std of -0.7."""
    std = RESIDUAL_INIT_STD if std is None else std
    sv = scale_vector(layout, scale)
    noise = scale_vector(layout, std)
    return tuple(float(v) for v in noise / sv)


class ResidualEnv:
    """A TaskEnv whose actions are residuals on `base` (PPO trains through it)."""

    def __init__(self, env: TaskEnv, base: Any, scale: np.ndarray) -> None:
        self.env, self.base, self.scale = env, base, np.asarray(scale, dtype=float)
        self._obs: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._obs = self.env.reset()
        return self._obs

    def step(self, action: np.ndarray) -> StepResult:
        if self._obs is None:
            self.reset()
        assert self._obs is not None
        res = self.env.step(self.base.act(self._obs) + self.scale * np.asarray(action))
        self._obs = res.obs
        return res

    def close(self) -> None:
        self.env.close()


class ResidualPolicy:
    """A trained residual network run on top of its base, as a Policy (deterministic).

    `gate`, if given, is one flag per one-hot object instance of the layout (bool
    [n_objects]), or at level `poses` per instance and goal pose ([n_objects, 4], the pose
    read from `goal_quat` after `observe_poses`): the correction acts only on the rows whose
    observed instance (`object_id`) and pose are on; the others run the base alone.
    `studio.learn.gate` chooses it on validation episodes, so a correction that lost an
    instance to its script does not ship there (docs/policies.md#the-gate)."""

    def __init__(self, base: Any, net: Any, scale: np.ndarray, gate: np.ndarray | None = None,
                 id_slice: slice | None = None) -> None:
        self.base, self.net, self.scale = base, net, np.asarray(scale, dtype=float)
        if gate is not None and id_slice is None:
            raise SimError("a gated residual policy needs the layout's object_id slice")
        self.gate = None if gate is None else np.asarray(gate, dtype=bool)
        self._id = id_slice
        self._pose_table: np.ndarray | None = None
        self._goal: slice | None = None

    def observe_poses(self, table: np.ndarray, goal_quat: slice) -> None:
        """Make a gate of cells ([n_objects, 4], level `poses`) read each row's goal pose from
        its observed `goal_quat` (`table`: `Task.pose_table`)."""
        if self.gate is None or self.gate.ndim != 2:
            raise SimError("only a gate of instances and goal poses reads the goal pose")
        self._pose_table, self._goal = np.asarray(table, dtype=float), goal_quat

    @property
    def branchable(self) -> bool:
        """Rows may branch when base and network can follow them (`can_branch`)."""
        from studio.task.protocol import can_branch

        return can_branch(self.base) and can_branch(self.net)

    def branch(self, index: np.ndarray) -> None:
        """The batch's rows become rows `index` of the current one (base and network)."""
        self.base.branch(index)
        self.net.branch(index)

    def memory(self) -> object:
        """A snapshot of base's and network's memory (`studio.task.protocol.snapshot`)."""
        from studio.task.protocol import snapshot

        return (snapshot(self.base), snapshot(self.net))

    def recall(self, memory: object) -> None:
        """Restore a `memory` snapshot."""
        from studio.task.protocol import recall

        pair: tuple[object, object] = memory  # type: ignore[assignment]
        recall(self.base, pair[0])
        recall(self.net, pair[1])

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        corr = self.scale * self.net.act(obs)
        if self.gate is not None:
            assert self._id is not None
            index = np.argmax(obs[:, self._id], axis=1)
            if self.gate.ndim == 2:
                if self._goal is None or self._pose_table is None:
                    raise SimError("a gate of goal poses needs observe_poses first")
                from studio.task.poses import observed_pose

                on = self.gate[index, observed_pose(self._pose_table, index,
                                                    obs[:, self._goal])]
            else:
                on = self.gate[index]
            corr = corr * on[:, None]
        return np.clip(self.base.act(obs) + corr, -1.0, 1.0)
