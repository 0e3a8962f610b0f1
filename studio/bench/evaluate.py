"""Metric evaluation benchmark: the fast force sweep against every level simulated (exact).

`studio.task.metric.evaluate` runs a goal's end force levels first and fills in the levels
between by bisection where the outcome falls monotonically (`studio.task.sweep`). This bench
scores each design twice in one run, fast and `exact`, alternating over `--rounds` so that a
busy machine slows both alike, and reports per design the control steps each simulated and
their ratio, the wall times, M and SE of each, |M_fast - M_exact| in units of the exact SE,
the cells the two disagree on, and the non-monotone cells the exact sweep found (the cells
where the fast sweep's assumption fails). The steps of the v2 loop, every row to its end, are
reported beside them (`row_steps_full`).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from studio.design import PRESETS, resolve_design
from studio.errors import StudioError

__all__ = ["add_arguments", "measure", "measure_one", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from studio.task.metric import DEFAULT_GOALS

    parser.add_argument("--design", action="append", default=None,
                        help="preset or design file (repeatable; default the four presets)")
    parser.add_argument("--policy", default="scripted",
                        help="'scripted' (default), 'expert' (the nearest shipped expert) or a "
                             "policy file")
    parser.add_argument("--goals", type=int, default=DEFAULT_GOALS,
                        help=f"episodes per instance and force level (default {DEFAULT_GOALS})")
    parser.add_argument("--rounds", type=int, default=1,
                        help="alternating measured rounds of each side (default 1)")
    parser.add_argument("--threads", type=int, default=2, help="physics threads (default 2)")


def measure_one(design_ref: str = "v5", policy_ref: str = "scripted", goals: int = 32,
                rounds: int = 1, threads: int = 2) -> dict[str, Any]:
    """Fast and exact evaluations of one design (module docstring)."""
    import torch

    from studio.policies.builtin import ScriptedPolicy
    from studio.policies.experts import nearest_seed_policy
    from studio.policies.factory import make_policy
    from studio.policies.place import task_for
    from studio.progress import terminal_bar
    from studio.task.metric import evaluate

    if rounds < 1 or goals < 1:
        raise StudioError(f"--rounds {rounds} and --goals {goals}: each must be >= 1")
    torch.set_num_threads(1)
    design = resolve_design(design_ref)
    task = task_for(design)
    if policy_ref == "scripted":
        def build() -> Any:
            return ScriptedPolicy(task)
        used = "scripted"
    else:
        expert = nearest_seed_policy(design) if policy_ref == "expert" else None
        if policy_ref == "expert" and expert is None:
            raise StudioError("no shipped expert to run; pass --policy scripted or a file")
        path = str(expert) if expert is not None else policy_ref
        used = f"expert {expert.name}" if expert is not None else policy_ref

        def build() -> Any:
            return make_policy(path, task)
    cfg = task.config
    walls: dict[str, list[float]] = {"fast": [], "exact": []}
    scores: dict[str, Any] = {}
    for r in range(rounds):
        for side in ("fast", "exact"):
            with terminal_bar(f"{design.name} round {r + 1}/{rounds} {side}", "episodes",
                              tty_only=False) as progress:
                ev = evaluate(task, build(), goals=goals, nthread=threads,
                              exact=side == "exact", progress_fn=progress)
            walls[side].append(ev.wall_s)
            scores[side] = ev
    a, b = scores["fast"], scores["exact"]
    differ = sum(int(x != y) for k in a.per_instance_goal
                 for x, y in zip(a.per_instance_goal[k], b.per_instance_goal[k], strict=True))
    units = len(task.scene.names) * goals
    steps, shared, levels = cfg.episode_steps, cfg.force_free_steps, cfg.force_levels
    ratios = [e / f for f, e in zip(walls["fast"], walls["exact"], strict=True)]
    return {
        "design": design.name, "policy": used, "goals": goals, "rounds": rounds,
        "threads": threads, "episodes": a.episodes, "levels": levels,
        "fast_wall_s": round(float(np.median(walls["fast"])), 2),
        "exact_wall_s": round(float(np.median(walls["exact"])), 2),
        "wall_ratio": round(float(np.median(ratios)), 3),
        "fast_steps": a.steps, "exact_steps": b.steps,
        "step_ratio": round(b.steps / max(1, a.steps), 3),
        "row_steps_full": units * shared + units * levels * (steps - shared),
        "fast_simulated": a.simulated, "exact_simulated": b.simulated,
        "auc_fast": round(a.auc, 4), "auc_exact": round(b.auc, 4),
        "auc_se": round(b.auc_se, 4),
        "diff_in_se": round(abs(a.auc - b.auc) / b.auc_se, 4) if b.auc_se > 0 else 0.0,
        "goal_cells_differ": differ, "non_monotone_cells": b.non_monotone,
        "metric_version": a.metric_version,
    }


def measure(designs: list[str] | None = None, policy_ref: str = "scripted", goals: int = 32,
            rounds: int = 1, threads: int = 2) -> dict[str, Any]:
    """The figures `studio bench evaluate --json` prints: `measure_one` per design and the
    smallest step ratio and largest |M_fast - M_exact| / SE over them."""
    rows = [measure_one(d, policy_ref, goals, rounds, threads)
            for d in (designs or list(PRESETS))]
    return {"designs": rows, "min_step_ratio": min(r["step_ratio"] for r in rows),
            "max_diff_in_se": max(r["diff_in_se"] for r in rows),
            "non_monotone_cells": sum(r["non_monotone_cells"] for r in rows),
            "cells": sum(r["episodes"] // r["levels"] for r in rows)}


def run(args: argparse.Namespace) -> dict[str, Any]:
    return measure(args.design, args.policy, args.goals, args.rounds, args.threads)
