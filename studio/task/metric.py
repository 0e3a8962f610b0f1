"""The robustness metric: success rate S(F) under an unknown external force, and its AUC M.

`M = (1/Fmax) * integral_0^Fmax S(F) dF` with Fmax = 1 N (the paper, DesignEvaluation),
by the trapezoid rule over an even grid of force levels (default 11: 0, 0.1, ..., 1 N). Each
instance runs `goals` episodes per force level; goal `g` of an instance has the same start
pose, goal and force direction at every level (common random numbers), so S(F) falls with F
only because of the force. M per instance, then averaged over the instances (as the paper
averages over its 18), reported in percent.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from studio.errors import SimError
from studio.progress import Progress, ProgressFn
from studio.task.auc import auc, check_force_grid, force_grid
from studio.task.env import Task, TaskEnv
from studio.task.instances import InstanceSpec
from studio.task.protocol import Policy, layout_of
from studio.task.spaces import check_layout

__all__ = ["DEFAULT_GOALS", "Evaluation", "evaluate", "score"]

DEFAULT_GOALS = 8
"""Episodes per instance and force level by default (the paper: 256); sized so one design's
full evaluation (18 instances x 11 forces x 8 goals = 1584 episodes) fits a minute on 2 cores."""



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
        return {
            "auc": round(self.auc, 4),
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
        }


def evaluate(task: Task, policy: Policy, *, forces: Sequence[float] | np.ndarray | None = None,
             goals: int = DEFAULT_GOALS, instances: Sequence[str] | None = None, seed: int = 0,
             nthread: int | None = None, max_batch: int = 4096,
             progress_fn: ProgressFn | None = None) -> Evaluation:
    """Run `goals` episodes per instance and force level, and score them.

    Args:
      task: the task (hand, instances, config); its layout is checked against the policy's.
      policy: maps observations [N, obs_dim] to actions [N, act_dim].
      forces: the force grid [N], strictly increasing from 0; default 11 levels to 1 N.
      goals: episodes per instance and force level.
      instances: instance names to evaluate (default: all of the task's).
      seed: episode seed; the same seed gives the same scores.
      nthread: physics threads (default: all cores).
      max_batch: most simulations stepped together (bounds memory).
      progress_fn: called with a `Progress` in control steps after every step.
    """
    t0 = time.perf_counter()
    grid = force_grid() if forces is None else check_force_grid(forces)
    if isinstance(goals, bool) or not isinstance(goals, (int, np.integer)) or goals < 1:
        raise SimError(f"goals = {goals!r} per instance; must be an integer >= 1")
    declared = layout_of(policy)
    if declared is not None:
        check_layout(task.layout, declared)
    names = list(task.scene.names if instances is None else instances)
    if not names:
        raise SimError("no object instance to evaluate")
    inst = np.array([task.scene.index(n) for n in names], dtype=int)
    # One row per (instance, force, goal); key = (one-hot index, goal) is shared across forces.
    ii, ff, gg = np.meshgrid(inst, np.arange(grid.size), np.arange(goals), indexing="ij")
    ii, ff, gg = ii.ravel(), ff.ravel(), gg.ravel()
    keys = task.onehot_index[ii] * 1_000_003 + gg
    success = np.zeros(ii.size, dtype=bool)
    diverged = 0
    steps = task.config.episode_steps
    nbatch = math.ceil(ii.size / max_batch)
    total, done = nbatch * steps, 0
    for b in range(nbatch):
        rows = np.arange(b * max_batch, min((b + 1) * max_batch, ii.size))
        with TaskEnv(task, ii[rows], grid[ff[rows]], seed=seed, keys=keys[rows],
                     nthread=nthread, auto_reset=False) as env:
            obs = env.observe()
            for _ in range(steps):
                out = env.step(policy.act(obs))
                obs = out.obs
                done += 1
                if progress_fn is not None:
                    progress_fn(Progress(done, total, "steps"))
            success[rows] = out.success
            diverged += int(env.diverged.sum())
    curves, per_instance, per_object, m = score(task.scene.instances, grid, ii, ff, success)
    return Evaluation(curves=curves, auc=m, per_instance=per_instance, per_object=per_object,
                      forces=tuple(grid.tolist()), episodes=int(success.size),
                      wall_s=time.perf_counter() - t0, level=task.config.level,
                      metric_version=task.config.metric_version, goals=int(goals), seed=seed,
                      diverged=diverged)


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
    per_instance = {str(n): 100.0 * auc(grid, g["success"].to_numpy())
                    for n, g in curves.groupby("instance", sort=False)}
    by_object: dict[str, list[float]] = {}
    for n, g in curves.groupby("instance", sort=False):
        by_object.setdefault(str(g["object"].iloc[0]), []).append(per_instance[str(n)])
    per_object = {k: float(np.mean(v)) for k, v in by_object.items()}
    return curves, per_instance, per_object, float(np.mean(list(per_instance.values())))
