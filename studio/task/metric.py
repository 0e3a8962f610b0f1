"""The robustness metric: success rate S(F) under an unknown external force, and its AUC M.

`M = (1/Fmax) * integral_0^Fmax S(F) dF` with Fmax = 1 N (the paper, DesignEvaluation),
by the trapezoid rule over an even grid of force levels (default 11: 0, 0.1, ..., 1 N). Each
instance runs `goals` episodes per force level; goal `g` of an instance has the same start
pose, goal and force direction at every level (common random numbers), so S(F) falls with F
only because of the force. M per instance, then averaged over the instances (as the paper
averages over its 18), reported in percent.

Noise: goal index g is one replicate of the whole benchmark (one episode per instance and
force); M_g averages its instances' AUCs, M is the mean of the M_g, and its standard error
is sd(M_g) / sqrt(G) (`Evaluation.auc_se`). Every design sees the same episodes at a seed,
so two designs are compared by the paired differences M_g(B) - M_g(A) (`paired_difference`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import mujoco
import numpy as np
import pandas as pd

from studio.errors import SimError
from studio.progress import ProgressFn
from studio.task.auc import CI95_Z, auc, check_force_grid, force_grid, mean_se
from studio.task.definition import TaskConfig
from studio.task.env import Task
from studio.task.instances import InstanceSpec
from studio.task.protocol import Policy, layout_of
from studio.task.spaces import check_layout
from studio.task.sweep import ForceSweep, episode_key

__all__ = ["DEFAULT_GOALS", "Evaluation", "ForceSweep", "cell_goal_scores", "combine",
           "episode_key",
           "evaluate", "goal_scores", "instance_goal_scores", "paired_difference",
           "pose_scores", "score"]

DEFAULT_GOALS = 32
"""Episodes per instance and force level by default (the paper: 256): 18 x 11 x 32 = 6,336
episodes of 5 s, sized so scripted v5's auc_se is at most 1 point; the trade-off against wall
time is in docs/task-and-metric.md#noise-standard-error-and-paired-comparison."""


@dataclass(frozen=True)
class Evaluation:
    """Scores of one policy on one hand."""

    curves: pd.DataFrame = field(repr=False)
    """Per instance and force: columns instance, object, scale, force [N], success [0..1],
    episodes."""
    auc: float
    """M averaged over the instances [%]."""
    per_instance: dict[str, float]
    """M of each instance [%]."""
    per_object: dict[str, float]
    """M of each object, averaged over its evaluated scales [%]."""
    forces: tuple[float, ...]
    """The force grid [N]."""
    episodes: int
    """Episodes run."""
    wall_s: float
    """Wall time of the evaluation [s]."""
    level: str
    """Task level (grasp or reorient)."""
    metric_version: str
    """Task rules and tolerances the score was measured under (TaskConfig.metric_version)."""
    goals: int
    """Episodes per instance and force level."""
    seed: int
    """Seed of the episodes."""
    diverged: int = 0
    """Episodes whose physics raised a MuJoCo warning (counted as failures)."""
    per_goal: tuple[float, ...] = ()
    """M of each goal index (averaged over the instances) [%], [goals]; their mean is `auc`."""
    force_onset_s: float = 0.0
    """Time the external force switched on [s] (TaskConfig.force_onset_s)."""
    ablate: tuple[str, ...] = ()
    """Diagnostic ablations of the hand (TaskConfig.ablate); empty for a real score."""
    per_pose: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Level `poses`: per goal pose, `auc` and `auc_se` [%], `success_at_zero` [0..1] and
    `episodes` (`pose_scores`); empty at the other levels."""
    physics: str = ""
    """MuJoCo version the episodes ran on (`mujoco.__version__`): part of what a score means,
    since a MuJoCo release can move it (docs/task-and-metric.md#physics-version)."""
    per_instance_goal: dict[str, tuple[float, ...]] = field(default_factory=dict, repr=False)
    """M of each instance at each goal index [%], [goals] per instance (`instance_goal_scores`):
    what a per-instance paired comparison needs; not in `to_json`."""
    simulated: int = 0
    """Episodes simulated (the rest of `episodes` were filled in by the force sweep or
    settled by a rule of the metric, `ForceSweep`)."""
    steps: int = 0
    """Control steps simulated, summed over rows (the prefix every level shares counted
    once per goal)."""
    non_monotone: int = 0
    """(instance, goal) cells whose outcome was seen to rise with the force (every level of
    them ran); in `exact` mode, every such cell."""
    exact: bool = False
    """Every force level of every goal was simulated (`evaluate(exact=True)`)."""
    goal_offset: int = 0
    """First goal index of the evaluation (`evaluate(goal_offset=...)`): its goals are
    `goal_offset .. goal_offset + goals - 1`."""

    @property
    def auc_se(self) -> float:
        """Standard error of `auc` over goals, sd(per_goal) / sqrt(goals) [%] (NaN at 1 goal)."""
        return mean_se(self.per_goal)[1] if self.per_goal else float("nan")

    @property
    def auc_ci95(self) -> tuple[float, float]:
        """95 % interval of `auc`, auc -+ 1.96 x auc_se [%] (normal approximation)."""
        se = self.auc_se
        return (self.auc - CI95_Z * se, self.auc + CI95_Z * se)

    @property
    def curve(self) -> pd.DataFrame:
        """Mean success over the instances at each force: columns force, success."""
        return self.curves.groupby("force", as_index=False)["success"].mean()

    @property
    def success_at_zero(self) -> float:
        """S(0) averaged over the instances [0..1]."""
        return float(self.curve["success"].iloc[0])

    def to_json(self) -> dict[str, Any]:
        """The document `studio evaluate --json` prints."""
        se, (lo, hi) = self.auc_se, self.auc_ci95
        finite = math.isfinite(se)
        return {
            "auc": round(self.auc, 4),
            "auc_se": round(se, 4) if finite else None,
            "auc_ci95": [round(lo, 4), round(hi, 4)] if finite else None,
            "success_at_zero": round(self.success_at_zero, 6),
            "per_object": {k: round(v, 4) for k, v in self.per_object.items()},
            "per_instance": {k: round(v, 4) for k, v in self.per_instance.items()},
            "curve": [{"force": round(float(f), 6), "success": round(float(s), 6)}
                      for f, s in zip(self.curve["force"], self.curve["success"], strict=True)],
            "episodes": self.episodes,
            "wall_s": round(self.wall_s, 3),
            "level": self.level,
            "metric_version": self.metric_version,
            "goals": self.goals,
            "seed": self.seed,
            "diverged": self.diverged,
            "force_onset_s": self.force_onset_s,
            "ablate": list(self.ablate),
            "per_goal": [round(v, 4) for v in self.per_goal],
            "sweep": {"exact": self.exact, "simulated": self.simulated, "steps": self.steps,
                      "non_monotone": self.non_monotone},
            **({"mujoco": self.physics} if self.physics else {}),
            **({"per_pose": self.per_pose} if self.per_pose else {}),
        }


def evaluate(task: Task, policy: Policy, *, forces: Sequence[float] | np.ndarray | None = None,
             goals: int = DEFAULT_GOALS, instances: Sequence[str] | None = None, seed: int = 0,
             nthread: int | None = None, max_batch: int = 4096, exact: bool = False,
             goal_offset: int = 0, progress_fn: ProgressFn | None = None) -> Evaluation:
    """Run `goals` episodes per instance and force level, and score them.

    A goal's episodes at the force levels are the same until the force's onset, so a policy
    that can branch (`studio.task.protocol.can_branch`: the shipped ones) runs those first
    steps once per goal and then goes on at each level from the same state; every row ends
    where it would have run alone (tests/test_metric_branch.py). Other policies run every
    row from the start.

    The force sweep (`sweep`) is fast by default: per (instance, goal) the end levels run
    first, and the levels between are filled in by bisection where the outcome falls from
    success to failure (outcomes are monotone in the force magnitude in 99-99.7 % of cells,
    docs/task-and-metric.md); where the end levels disagree the other way (failure at 0 N,
    success at Fmax: not monotone) every level runs. `exact` runs every level of every cell.
    At level grasp a goal whose object is not lifted at the hold time fails at every level
    without running them, and a row whose object has left the hand stops there (both rules
    of the metric, so neither changes an outcome).

    Args:
      task: the task (hand, instances, config); its layout is checked against the policy's.
      policy: maps observations [N, obs_dim] to actions [N, act_dim].
      forces: the force grid [N], strictly increasing from 0; default the task's
        `force_levels` even levels to its `force_max` (a grid that differs is named in the
        evaluation's metric version).
      goals: episodes per instance and force level.
      instances: instance names to evaluate (default: all of the task's).
      seed: episode seed; the same seed gives the same scores.
      nthread: physics threads (default: all cores).
      max_batch: most simulations stepped together (bounds memory).
      exact: simulate every force level of every goal (no bisection).
      goal_offset: the first goal index: goals `goal_offset .. goal_offset + goals - 1` run,
        the same episodes as those goal indices of a longer evaluation at the seed (a batch
        of a race, joined to the batches before it by `combine`).
      progress_fn: called after every control step with a `Progress` in episodes whose
        outcome is known (a caller may raise from it to stop the evaluation).
    """
    t0 = time.perf_counter()
    cfg = task.config
    grid = (force_grid(cfg.force_levels, cfg.force_max) if forces is None
            else check_force_grid(forces))
    if isinstance(goals, bool) or not isinstance(goals, (int, np.integer)) or goals < 1:
        raise SimError(f"goals = {goals!r} per instance; must be an integer >= 1")
    if isinstance(goal_offset, bool) or not isinstance(goal_offset, (int, np.integer)) \
            or goal_offset < 0:
        raise SimError(f"goal_offset = {goal_offset!r}; must be an integer >= 0")
    declared = layout_of(policy)
    if declared is not None:
        check_layout(task.layout, declared)
    names = list(task.scene.names if instances is None else instances)
    if not names:
        raise SimError("no object instance to evaluate")
    inst = np.array([task.scene.index(n) for n in names], dtype=int)
    sweep = ForceSweep(task, policy, grid, seed=seed, nthread=nthread, max_batch=max_batch,
                       exact=exact, progress_fn=progress_fn)
    # Units are (instance, goal); a unit's episode key is shared by every force level.
    uk, ug = np.meshgrid(inst, goal_offset + np.arange(goals), indexing="ij")
    outcome = sweep.run(uk.ravel(), ug.ravel())  # [U, K]
    # One row per (instance, force, goal), in the order of the exact loop.
    aa, ff, gg = (a.ravel() for a in np.meshgrid(np.arange(inst.size), np.arange(grid.size),
                                                 np.arange(goals), indexing="ij"))
    ii = inst[aa]
    success = outcome[aa * goals + gg, ff]
    keys = episode_key(task.onehot_index[ii], goal_offset + gg)
    diverged = sweep.diverged
    curves, per_instance, per_object, m = score(task.scene.instances, grid, ii, ff, success)
    table = instance_goal_scores(grid, ii, ff, gg, success)  # [I, G], ascending index
    per_goal = table.mean(axis=0)
    order = np.unique(ii)
    per_instance_goal = {task.scene.instances[int(k)].name: tuple(table[j].tolist())
                         for j, k in enumerate(order.tolist())}
    per_pose: dict[str, dict[str, Any]] = {}
    if task.config.level == "poses":
        from studio.task.poses import POSES, episode_pose

        pose = np.array([episode_pose(k, 0, task.config.pose) for k in keys.tolist()])
        per_pose = pose_scores(grid, ii, ff, gg, pose, success, POSES)
    return Evaluation(curves=curves, auc=m, per_instance=per_instance, per_object=per_object,
                      forces=tuple(grid.tolist()), episodes=int(success.size),
                      wall_s=time.perf_counter() - t0, level=task.config.level,
                      metric_version=_version(cfg, grid), goals=int(goals), seed=seed,
                      diverged=diverged, per_goal=tuple(per_goal.tolist()),
                      force_onset_s=float(task.config.force_onset_s),
                      ablate=tuple(task.config.ablate), per_pose=per_pose,
                      physics=mujoco.__version__, per_instance_goal=per_instance_goal,
                      simulated=sweep.simulated, steps=sweep.steps,
                      non_monotone=sweep.non_monotone, exact=exact,
                      goal_offset=int(goal_offset))


def combine(first: Evaluation, second: Evaluation) -> Evaluation:
    """One evaluation of the goals of `first` followed by those of `second` (the next goal
    indices of the same seed): the evaluation a single `evaluate` of all those goals gives,
    up to `wall_s` (summed). A race scores a design batch by batch this way.

    Raises:
      SimError: the two are not consecutive goal batches of the same benchmark and seed.
    """
    for name in ("metric_version", "seed", "forces", "level", "force_onset_s", "ablate",
                 "physics"):
        if getattr(first, name) != getattr(second, name):
            raise SimError(f"combining evaluations needs the same {name}: "
                           f"{getattr(first, name)!r} vs {getattr(second, name)!r}")
    if list(first.per_instance) != list(second.per_instance):
        raise SimError("combining evaluations needs the same object instances")
    if second.goal_offset != first.goal_offset + first.goals:
        raise SimError(f"combining evaluations needs consecutive goals: goals "
                       f"{first.goal_offset}-{first.goal_offset + first.goals - 1}, then from "
                       f"{second.goal_offset}")
    if first.per_pose or second.per_pose:
        raise SimError("combining evaluations of level poses is not supported")
    a, b = first.curves, second.curves
    if list(a["instance"]) != list(b["instance"]) or list(a["force"]) != list(b["force"]):
        raise SimError("combining evaluations needs the same curve rows")
    ea, eb = a["episodes"].to_numpy(), b["episodes"].to_numpy()
    curves = a.copy()
    curves["episodes"] = ea + eb
    curves["success"] = (a["success"].to_numpy() * ea + b["success"].to_numpy() * eb) / (ea + eb)
    per_instance, per_object, m = _curve_scores(curves, np.asarray(first.forces))
    return replace(
        first, curves=curves, auc=m, per_instance=per_instance, per_object=per_object,
        episodes=first.episodes + second.episodes, wall_s=first.wall_s + second.wall_s,
        goals=first.goals + second.goals, diverged=first.diverged + second.diverged,
        per_goal=first.per_goal + second.per_goal,
        per_instance_goal={k: v + second.per_instance_goal[k]
                           for k, v in first.per_instance_goal.items()},
        simulated=first.simulated + second.simulated, steps=first.steps + second.steps,
        non_monotone=first.non_monotone + second.non_monotone,
        exact=first.exact and second.exact)


def _version(config: TaskConfig, grid: np.ndarray) -> str:
    """The metric version of an evaluation: the config's, naming the force grid measured."""
    if float(grid[-1]) == float(config.force_max) and grid.size == config.force_levels:
        return config.metric_version
    return replace(config, force_max=float(grid[-1]), force_levels=int(grid.size)).metric_version


def cell_goal_scores(task: Task, per_instance_goal: Mapping[str, Sequence[float]]
                     ) -> dict[str, tuple[float, ...]]:
    """An evaluation's per-goal M [%] (`Evaluation.per_instance_goal`, {instance: [G]}) per
    cell: at level `poses` with the four poses in turn, `instance/pose` for each pose class an
    observation can tell apart (`studio.task.poses.pose_classes`: cross3d's three axis-aligned
    poses are one cell, the sphere's four are one), each with the M of its goals in goal
    order; at any other level, or with one --pose, the instances as they are."""
    if task.config.level != "poses" or task.config.pose is not None:
        return {k: tuple(v) for k, v in per_instance_goal.items()}
    from studio.task.poses import POSES, episode_pose, pose_classes

    out: dict[str, tuple[float, ...]] = {}
    for name, values in per_instance_goal.items():
        k = task.scene.index(name)
        classes = pose_classes(task.pose_quat[k])
        onehot = int(task.onehot_index[k])
        cell = [int(classes[episode_pose(int(episode_key(onehot, g)), 0)])
                for g in range(len(values))]
        for c in sorted(set(cell)):
            out[f"{name}/{POSES[c]}"] = tuple(float(v) for v, cg in zip(values, cell,
                                                                        strict=True) if cg == c)
    return out


def pose_scores(forces: Sequence[float] | np.ndarray, instance: np.ndarray,
                force_index: np.ndarray, goal: np.ndarray, pose: np.ndarray,
                success: np.ndarray, names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Scores per goal pose (level `poses`): for pose p, M over the (instance, goal) episodes
    of that pose, its SE over replicates (the j-th goal of pose p of every instance forms
    replicate j, as `goal_scores` does for the whole benchmark), S(0) and the episode count.

    Args:
      forces: the force grid [N], [K].
      instance, force_index, goal, pose: each episode's instance, force index, goal index
        and pose index, [E]; an (instance, goal) has one pose at every force.
      success: each episode's outcome (bool), [E].
      names: pose names by index.
    """
    grid = check_force_grid(forces)
    instance, force_index, goal, pose = (np.asarray(a, dtype=int) for a in
                                         (instance, force_index, goal, pose))
    inst, goals = np.unique(instance), np.unique(goal)
    table = np.full((inst.size, goals.size, grid.size), np.nan)
    ik, ig = np.searchsorted(inst, instance), np.searchsorted(goals, goal)
    table[ik, ig, force_index] = np.asarray(success, dtype=float)
    which = np.full((inst.size, goals.size), -1)
    which[ik, ig] = pose
    area = 100.0 * np.sum(0.5 * (table[..., 1:] + table[..., :-1]) * np.diff(grid),
                          axis=-1) / grid[-1]  # (instances, goals)
    out: dict[str, dict[str, Any]] = {}
    for p, name in enumerate(names):
        cols = [np.flatnonzero(which[k] == p) for k in range(inst.size)]
        n = min(len(c) for c in cols)
        if n == 0:
            continue
        reps = np.array([np.mean([area[k, c[j]] for k, c in enumerate(cols)])
                         for j in range(n)])
        m, se = mean_se(reps)
        s0 = np.mean([table[k, c[:n], 0].mean() for k, c in enumerate(cols)])
        out[name] = {"auc": round(float(m), 4),
                     "auc_se": round(float(se), 4) if math.isfinite(se) else None,
                     "success_at_zero": round(float(s0), 6),
                     "episodes": int(n * inst.size * grid.size)}
    return out


def instance_goal_scores(forces: Sequence[float] | np.ndarray, instance: np.ndarray,
                         force_index: np.ndarray, goal: np.ndarray, success: np.ndarray
                         ) -> np.ndarray:
    """M of each instance at each goal index [%], [I, G] (instances and goals in ascending
    index order): the AUC of the single-episode curve of that instance at that goal.

    Args:
      forces: the force grid [N], [K].
      instance, force_index, goal: each episode's instance, force index and goal index, [E];
        every (instance, goal) needs one episode at every force.
      success: each episode's outcome (bool), [E].
    """
    grid = check_force_grid(forces)
    instance, force_index, goal = (np.asarray(a, dtype=int) for a in
                                   (instance, force_index, goal))
    inst = np.unique(instance)
    goals = np.unique(goal)
    table = np.full((inst.size, goals.size, grid.size), np.nan)
    table[np.searchsorted(inst, instance), np.searchsorted(goals, goal), force_index] = (
        np.asarray(success, dtype=float))
    if np.isnan(table).any():
        raise SimError("goal_scores needs one episode per instance, goal and force level")
    s = table
    area = np.sum(0.5 * (s[..., 1:] + s[..., :-1]) * np.diff(grid), axis=-1) / grid[-1]
    return 100.0 * area


def goal_scores(forces: Sequence[float] | np.ndarray, instance: np.ndarray,
                force_index: np.ndarray, goal: np.ndarray, success: np.ndarray) -> np.ndarray:
    """M of each goal index [%], [G]: per instance the AUC of its single-episode curve at that
    goal (`instance_goal_scores`), averaged over the instances; the mean over goals is the
    evaluation's M."""
    return instance_goal_scores(forces, instance, force_index, goal, success).mean(axis=0)


def paired_difference(a: Evaluation, b: Evaluation) -> dict[str, Any]:
    """M(B) - M(A) with its paired standard error over goal indices.

    Both evaluations must have run the same episodes: the same metric version, seed, goals,
    force grid, instances and MuJoCo (where both recorded it); every design sees the same
    starts, goals and force directions at a seed, so d_g = M_g(B) - M_g(A) are paired and
    diff_se = sd(d_g) / sqrt(G).
    Returns `{"auc_a", "auc_b", "diff", "diff_se", "diff_ci95", "goals", "episodes"}`
    (`episodes`: per design).
    """
    for name in ("metric_version", "seed", "goals", "forces"):
        if getattr(a, name) != getattr(b, name):
            raise SimError(f"paired comparison needs the same {name}: "
                           f"{getattr(a, name)!r} vs {getattr(b, name)!r}")
    if a.physics and b.physics and a.physics != b.physics:
        raise SimError(f"paired comparison needs the same physics: MuJoCo {a.physics} vs "
                       f"{b.physics}")
    if list(a.per_instance) != list(b.per_instance):
        raise SimError("paired comparison needs the same object instances: "
                       f"{', '.join(a.per_instance)} vs {', '.join(b.per_instance)}")
    d = np.asarray(b.per_goal) - np.asarray(a.per_goal)
    diff, se = mean_se(d)
    finite = math.isfinite(se)
    return {"auc_a": round(a.auc, 4), "auc_b": round(b.auc, 4), "diff": round(diff, 4),
            "diff_se": round(se, 4) if finite else None,
            "diff_ci95": ([round(diff - CI95_Z * se, 4), round(diff + CI95_Z * se, 4)]
                          if finite else None),
            "goals": a.goals, "episodes": a.episodes}


def score(instances: Sequence[InstanceSpec], forces: Sequence[float] | np.ndarray,
          instance: np.ndarray, force_index: np.ndarray, success: np.ndarray
          ) -> tuple[pd.DataFrame, dict[str, float], dict[str, float], float]:
    """Success curves and AUCs from episode outcomes.

    Args:
      instances: the instances rows refer to.
      forces: the force grid [N], [K].
      instance: each episode's index into `instances`, [E].
      force_index: each episode's index into `forces`, [E].
      success: each episode's outcome (bool), [E].

    Returns:
      (curves, per_instance M [%], per_object M [%], M [%]) as in `Evaluation`.
    """
    grid = check_force_grid(forces)
    success = np.asarray(success, dtype=bool)
    records = []
    for k in dict.fromkeys(np.asarray(instance).tolist()):
        for j, f in enumerate(grid.tolist()):
            sel = (instance == k) & (force_index == j)
            if not sel.any():
                raise SimError(f"instance {instances[k].name!r} has no episode at {f:g} N")
            records.append({"instance": instances[k].name,
                            "object": instances[k].object or instances[k].name,
                            "scale": instances[k].scale, "force": f,
                            "success": float(success[sel].mean()), "episodes": int(sel.sum())})
    curves = pd.DataFrame.from_records(records)
    per_instance, per_object, m = _curve_scores(curves, grid)
    return curves, per_instance, per_object, m


def _curve_scores(curves: pd.DataFrame, grid: np.ndarray
                  ) -> tuple[dict[str, float], dict[str, float], float]:
    """(per_instance M, per_object M, M) [%] of success curves (`Evaluation.curves`)."""
    per_instance = {str(n): 100.0 * auc(grid, g["success"].to_numpy())
                    for n, g in curves.groupby("instance", sort=False)}
    by_object: dict[str, list[float]] = {}
    for n, g in curves.groupby("instance", sort=False):
        by_object.setdefault(str(g["object"].iloc[0]), []).append(per_instance[str(n)])
    per_object = {k: float(np.mean(v)) for k, v in by_object.items()}
    return per_instance, per_object, float(np.mean(list(per_instance.values())))
