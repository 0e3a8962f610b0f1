"""The gate of a residual policy: where its learned correction is validated to help.

PPO improves a residual policy's average return over all object instances at once, and it
can trade them: the v5 expert learned an in-hand correction that took cross3d_0.75 from 6 to
41 % but dropped board_1 from 88 to 25 % (the board slipped out at lift-off). The gate keeps
each gain and refuses each loss, instance by instance, on episodes of their own:

- score the ungated residual and its base on the same `goals` x force episodes at
  `GATE_SEED` (a seed no report uses: the reports' default is 0);
- per instance, the paired differences d_g = M_g(residual) - M_g(base) over goal indices;
- the correction acts on an instance only if mean(d) > `GATE_MARGIN_SE` x its paired SE
  (and > 0); elsewhere the policy is its base.

At level `poses` the unit is a cell, an instance and a goal pose: the pose is observed too
(`goal_quat`; poses whose goal orientation is the same, cross3d's three axis-aligned ones and
the sphere's four, are one cell), and a correction may help an instance in one pose and hurt
it in another.

The instance is observed (`object_id` is one-hot per instance), so a gated policy is a
policy of its observation like any other. Its score must be measured at another seed: the
gate chose on `GATE_SEED`'s episodes, so a score there is biased upward. This is safe policy
improvement in the sense of Thomas et al. 2015 ("High confidence policy improvement"):
deploy a learned change only where a held-out test says it beats the baseline.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from studio.errors import SimError
from studio.progress import ProgressFn

__all__ = ["GATE_CELL_GOALS", "GATE_GOALS", "GATE_MARGIN_SE", "GATE_SEED", "decide", "gate_policy",
           "select_gate"]

GATE_SEED = 1009
"""Episode seed of the gate's validation episodes (never a report's seed)."""
GATE_GOALS = 16
"""Goal indices per instance and force level of the gate's validation (18 x 11 x 16 = 3,168
episodes per policy)."""
GATE_CELL_GOALS = 32
"""Goal indices of the gate's validation at level `poses`, where it decides per cell: 8 per
instance and pose (18 x 11 x 32 = 6,336 episodes per policy)."""
GATE_MARGIN_SE = 2.0
"""An instance's correction is kept only if it beats the base by more than this many paired
standard errors on the validation episodes."""


def decide(residual: dict[str, Any], base: dict[str, Any], margin_se: float = GATE_MARGIN_SE
           ) -> tuple[list[str], dict[str, dict[str, float]]]:
    """The gate's rule on per-instance, per-goal M [%] of the residual and of its base (each
    {instance: [G] values}, paired by goal index): (instances where it is on, per instance
    {diff, diff_se}). On: mean(d) > 0 and mean(d) > margin_se x SE(d), d = residual - base."""
    from studio.task.auc import mean_se

    on: list[str] = []
    rows: dict[str, dict[str, float]] = {}
    for name, values in residual.items():
        d = np.asarray(values, dtype=float) - np.asarray(base[name], dtype=float)
        diff, se = mean_se(d)
        rows[name] = {"diff": round(diff, 4), "diff_se": round(se, 4)}
        if diff > 0 and diff > margin_se * se:
            on.append(name)
    return on, rows


def select_gate(task: Any, policy_path: str | Path, *, goals: int | None = None,
                seed: int = GATE_SEED, margin_se: float = GATE_MARGIN_SE,
                forces: Any = None, progress_fn: ProgressFn | None = None) -> dict[str, Any]:
    """Validate a residual policy's correction per instance against its base (module
    docstring) and return the gate record: `on` (instance names), `seed`, `goals`,
    `margin_se`, `metric_version` and `per_instance` ({name: residual, base, diff, diff_se}
    [%]). At level `poses` (the four poses in turn) it decides per cell instead, an instance
    and a goal pose its observation tells apart (`cell_goal_scores`): `on` names cells
    (`pen_1/vertical`) and `per_cell` holds their rows; use a multiple of 4 goals (8 or more
    give each cell a paired SE of its own). `forces`: the force grid (default the
    metric's; `goals` defaults to GATE_GOALS, GATE_CELL_GOALS at level `poses`)."""
    from studio.policies.checkpoint import PPOPolicy, load_policy
    from studio.policies.residual import base_policy
    from studio.progress import Progress
    from studio.task.metric import cell_goal_scores, evaluate

    cells = task.config.level == "poses" and task.config.pose is None
    if goals is None:
        goals = GATE_CELL_GOALS if cells else GATE_GOALS
    if isinstance(goals, bool) or not isinstance(goals, int) or goals < 2:
        raise SimError(f"gate goals = {goals!r}; must be an integer >= 2 (a paired SE needs "
                       f"two goal indices)")
    if not (np.isfinite(margin_se) and margin_se >= 0):
        raise SimError(f"gate margin = {margin_se!r} standard errors; must be finite and >= 0")
    policy = load_policy(policy_path, task)
    if not isinstance(policy, PPOPolicy) or policy.residual is None:
        raise SimError(f"policy {str(policy_path)!r} is not a residual policy (a ppo "
                       f"checkpoint with a base); only a residual has a correction to gate")
    policy.residual.gate = None  # validate the correction everywhere
    base = base_policy(policy.base, task, policy.grasp_choice)  # its own script's grasps
    results = {}
    for i, (label, pol) in enumerate((("residual", policy), ("base", base))):
        def fn(p: Progress, i: int = i) -> None:
            if progress_fn is not None:
                progress_fn(Progress(i * p.total + p.done, 2 * p.total, p.unit))
        results[label] = evaluate(task, pol, forces=forces, goals=goals, seed=seed,
                                  progress_fn=fn)
    res, bas = results["residual"], results["base"]
    record = {"seed": int(seed), "goals": int(goals), "margin_se": float(margin_se),
              "metric_version": res.metric_version, "base": policy.base,
              "auc_residual": round(res.auc, 4), "auc_base": round(bas.auc, 4)}
    if cells:
        # Per cell (instance and observed goal pose): a correction that helps one pose of an
        # instance and hurts another is kept where it helps.
        cell_res = cell_goal_scores(task, res.per_instance_goal)
        cell_bas = cell_goal_scores(task, bas.per_instance_goal)
        on, rows = decide(cell_res, cell_bas, margin_se)
        per_cell = {name: {"residual": round(float(np.mean(cell_res[name])), 4),
                           "base": round(float(np.mean(cell_bas[name])), 4), **rows[name]}
                    for name in cell_res}
        return {"on": on, **record, "per_cell": per_cell}
    on, rows = decide(res.per_instance_goal, bas.per_instance_goal, margin_se)
    per_instance = {name: {"residual": round(res.per_instance[name], 4),
                           "base": round(bas.per_instance[name], 4), **rows[name]}
                    for name in res.per_instance}
    return {"on": on, **record, "per_instance": per_instance}


def gate_policy(policy_path: str | Path, gate: dict[str, Any],
                out: str | Path | None = None) -> Path:
    """Write the policy of `policy_path` with `gate` (a `select_gate` record) to `out`
    (default: in place), atomically; the weights are unchanged."""
    import io

    import torch

    from studio.atomic import write_bytes_atomic
    from studio.policies.checkpoint import gate_mask, load_checkpoint

    layout, doc = load_checkpoint(policy_path)
    gate_mask(layout, gate, path=str(policy_path))  # names it can apply
    doc = {**doc, "gate": gate}
    buf = io.BytesIO()
    torch.save(doc, buf)
    return write_bytes_atomic(Path(out if out is not None else policy_path), buf.getvalue())
