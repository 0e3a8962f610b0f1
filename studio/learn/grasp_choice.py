"""Grasp choice from episodes: which of the planner's candidate grasps each instance plays.

The scripted planner (`studio.policies.scripted`) picks an instance's grasp from one trial per
candidate: the object at the origin, hand yaw 0, no goal. The benchmark's episodes differ
(the object anywhere in its start region, at any yaw, under a force), and on some instances
a candidate the planner ranked lower holds where its pick does not.

`select_grasps` learns the choice from experience, as a bandit over the planner's candidates:

- score the planner's script and, for each candidate index c, the script that plays
  candidate c on every instance that has it, on the same `goals` x force episodes at
  `CHOICE_SEED` (a seed no report, gate or focus uses);
- per cell (an instance at level grasp; an instance and goal pose at level poses, whose
  goals cycle through the poses), the paired differences d_g = M_g(c) - M_g(planner) over
  the cell's goal indices of the best candidate;
- the cell plays that candidate only if mean(d) > `CHOICE_MARGIN_SE` x its paired SE (and >
  0); elsewhere the planner's pick stays.

The choice becomes part of a residual policy's base (`grasp_choice` in its checkpoint and
training config), so a policy trained with it is scored against the planner's script like
any other: what the choice adds is measured, never assumed. Measured on v3 and on v5 at level
poses: docs/policies.md#grasp-choice.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from studio.errors import SimError
from studio.progress import ProgressFn

__all__ = ["CHOICE_GOALS", "CHOICE_MARGIN_SE", "CHOICE_SEED", "choose_cells", "select_grasps"]

CHOICE_SEED = 3001
"""Episode seed of the choice's episodes (not a report's 0, the gate's 1009 or the focus's
2003)."""
CHOICE_GOALS = 16
"""Goal indices per instance and force level of the choice's episodes (level poses: 4 per
instance and pose)."""
CHOICE_MARGIN_SE = 2.0
"""A candidate replaces the planner's pick only if it beats it by more than this many paired
standard errors on the choice's episodes."""


def choose_cells(planner: dict[str, list[float]], candidates: dict[str, dict[str, list[float]]],
                 margin_se: float = CHOICE_MARGIN_SE) -> tuple[dict[str, str], dict[str, Any]]:
    """The rule on per-cell, per-goal M [%]: `planner` {cell: [G]} and `candidates` {label of
    cell: ...} as {cell: {label: [G]}}, paired by goal. Returns ({cell: label} where the best
    candidate beats the planner by > margin_se paired SE and > 0, per cell {best, planner,
    candidate, diff, diff_se})."""
    from studio.task.auc import mean_se

    choice: dict[str, str] = {}
    rows: dict[str, Any] = {}
    for cell, base in planner.items():
        b = np.asarray(base, dtype=float)
        best, best_d = None, None
        for label, values in candidates.get(cell, {}).items():
            d = np.asarray(values, dtype=float) - b
            if best_d is None or d.mean() > best_d.mean():
                best, best_d = label, d
        if best is None or best_d is None:
            continue
        diff, se = mean_se(best_d)
        rows[cell] = {"best": best, "planner": round(float(b.mean()), 4),
                      "candidate": round(float(b.mean() + diff), 4), "diff": round(diff, 4),
                      "diff_se": round(se, 4) if np.isfinite(se) else None}
        if diff > 0 and np.isfinite(se) and diff > margin_se * se:
            choice[cell] = best
    return choice, rows


def _cells(task: Any, ev: Any) -> dict[str, list[float]]:
    """Per-goal M of an evaluation by cell: instance (level grasp) or instance/pose (poses,
    each goal's pose as the task draws it)."""
    if task.config.level != "poses":
        return {k: list(v) for k, v in ev.per_instance_goal.items()}
    from studio.task.metric import episode_key
    from studio.task.poses import POSES, episode_pose

    out: dict[str, list[float]] = {}
    for name, values in ev.per_instance_goal.items():
        onehot = int(task.onehot_index[task.scene.index(name)])
        for g, v in enumerate(values):
            pose = POSES[episode_pose(episode_key(onehot, g), 0, task.config.pose)]
            out.setdefault(f"{name}/{pose}", []).append(float(v))
    return out


def select_grasps(task: Any, *, goals: int = CHOICE_GOALS, seed: int = CHOICE_SEED,
                  margin_se: float = CHOICE_MARGIN_SE, forces: Any = None,
                  progress_fn: ProgressFn | None = None) -> dict[str, Any]:
    """Choose each cell's grasp from episodes (module docstring) for `task`'s design (level
    grasp or poses) and return the record: `choice` ({cell: label}), `seed`, `goals`,
    `margin_se`, `level`, `metric_version`, `auc_planner`, `auc_chosen` (the planner's M and
    the chosen script's estimate on these episodes; biased upward: they chose it) and
    `per_cell`. `forces`: the force grid (default the metric's)."""
    from studio.model.grasp_plan import candidate_grasps, pose_candidates
    from studio.model.objects import INSTANCES
    from studio.policies.builtin import ScriptedPolicy
    from studio.progress import Progress
    from studio.task.metric import evaluate

    level = task.config.level
    if level not in ("grasp", "poses"):
        raise SimError(f"a grasp choice is made at level grasp or poses; got {level!r}")
    if task.design is None:
        raise SimError("a grasp choice needs a task built for a design")
    if isinstance(goals, bool) or not isinstance(goals, int) or goals < 2 or \
            (level == "poses" and goals < 8):
        raise SimError(f"grasp choice goals = {goals!r}; must be an integer >= 2 (>= 8 at "
                       f"level poses: two goals per pose for a paired SE)")
    if not (np.isfinite(margin_se) and margin_se >= 0):
        raise SimError(f"grasp choice margin = {margin_se!r} standard errors; must be finite "
                       f"and >= 0")
    make = pose_candidates if level == "poses" else candidate_grasps
    here = set(task.scene.names)
    labels = {i.key: [c.label for c in make(task.design, i)] for i in INSTANCES if i.key in here}
    width = max(len(v) for v in labels.values())
    # Run 0 is the planner's script; run c + 1 plays candidate c wherever it exists.
    runs = [{k: v[c] for k, v in labels.items() if c < len(v)} for c in range(width)]

    def fn(r: int) -> ProgressFn:
        def report(p: Progress) -> None:
            if progress_fn is not None:
                progress_fn(Progress(r * p.total + p.done, (len(runs) + 1) * p.total, p.unit))
        return report

    ev = evaluate(task, ScriptedPolicy(task), goals=goals, seed=seed, forces=forces,
                  progress_fn=fn(0))
    planner, auc_planner = _cells(task, ev), float(ev.auc)
    cands: dict[str, dict[str, list[float]]] = {}
    for r, names in enumerate(runs, start=1):
        if level == "poses":
            from studio.task.poses import POSES

            chosen = {f"{k}/{p}": lab for k, lab in names.items() for p in POSES}
        else:
            chosen = dict(names)
        ev = evaluate(task, ScriptedPolicy(task, chosen=chosen), goals=goals, seed=seed,
                      forces=forces, instances=list(names), progress_fn=fn(r))
        for cell, values in _cells(task, ev).items():
            cands.setdefault(cell, {})[names[cell.split("/")[0]]] = values
    choice, per_cell = choose_cells(planner, cands, margin_se)
    # A cell is an instance, or a quarter of an instance's goals: either way 1/len(planner)
    # of M (with a multiple of 4 goals).
    gain = sum(per_cell[c]["diff"] for c in choice) / max(1, len(planner))
    return {"choice": choice, "seed": int(seed), "goals": int(goals),
            "margin_se": float(margin_se), "level": level,
            "metric_version": task.config.metric_version,
            "auc_planner": round(auc_planner, 4),
            "auc_chosen": round(auc_planner + gain, 4), "per_cell": per_cell}
