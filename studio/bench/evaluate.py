"""Metric evaluation benchmark: branched at the force's onset against every row from the start.

A goal's episodes at the 11 force levels are the same until the force switches on (3 s of
5 s), so `studio.task.metric.evaluate` runs those steps once per goal and branches into the
levels (`can_branch`). This bench scores one design twice in one run, branched and with
branching off (the same policy behind a wrapper without `branch`), alternating over
`--rounds` so a busy machine slows both alike, and reports the wall-time ratio (median over
rounds), the row-steps each side simulated, and whether the two scores are identical: every
instance's success at every force and goal, so the speed-up changes no score.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from studio.design import resolve_design
from studio.errors import StudioError

__all__ = ["Unbranched", "add_arguments", "measure", "run"]


class Unbranched:
    """A policy run without branching: it has no `branch`, so every row starts at t = 0."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.layout = getattr(policy, "layout", None)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self.policy.act(obs))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--design", default="v5", help="preset or design file (default v5)")
    parser.add_argument("--policy", default="expert",
                        help="'scripted', 'expert' (the nearest shipped expert, default) or a "
                             "policy file")
    parser.add_argument("--goals", type=int, default=32,
                        help="episodes per instance and force level (default 32, the "
                             "reporting count; a search screens at 4)")
    parser.add_argument("--rounds", type=int, default=1,
                        help="alternating measured rounds of each side (default 1)")
    parser.add_argument("--threads", type=int, default=2, help="physics threads (default 2)")


def measure(design_ref: str = "v5", policy_ref: str = "expert", goals: int = 32,
            rounds: int = 1, threads: int = 2) -> dict[str, Any]:
    """The figures `studio bench evaluate --json` prints."""
    import torch

    from studio.policies.builtin import ScriptedPolicy
    from studio.policies.experts import nearest_seed_policy
    from studio.policies.factory import make_policy
    from studio.progress import terminal_bar
    from studio.task.auc import force_grid
    from studio.task.env import Task
    from studio.task.metric import evaluate

    if rounds < 1 or goals < 1:
        raise StudioError(f"--rounds {rounds} and --goals {goals}: each must be >= 1")
    torch.set_num_threads(1)
    design = resolve_design(design_ref)
    task = Task.for_design(design)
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
    steps, shared, levels = cfg.episode_steps, cfg.force_free_steps, len(force_grid())
    walls: dict[str, list[float]] = {"branched": [], "unbranched": []}
    scores: dict[str, Any] = {}
    for r in range(rounds):
        for side in ("branched", "unbranched"):
            pol = build() if side == "branched" else Unbranched(build())
            with terminal_bar(f"round {r + 1}/{rounds} {side}", "steps",
                              tty_only=False) as progress:
                ev = evaluate(task, pol, goals=goals, nthread=threads, progress_fn=progress)
            walls[side].append(ev.wall_s)
            scores[side] = ev
    a, b = scores["branched"], scores["unbranched"]
    identical = bool(a.curves.equals(b.curves) and a.per_instance_goal == b.per_instance_goal)
    units = len(task.scene.names) * goals
    ratios = [u / br for br, u in zip(walls["branched"], walls["unbranched"], strict=True)]
    return {
        "design": design.name, "policy": used, "goals": goals, "rounds": rounds,
        "threads": threads, "episodes": a.episodes,
        "branched_wall_s": round(float(np.median(walls["branched"])), 2),
        "unbranched_wall_s": round(float(np.median(walls["unbranched"])), 2),
        "speedup": round(float(np.median(ratios)), 3),
        "speedup_per_round": [round(r, 3) for r in ratios],
        "shared_steps": shared, "episode_steps": steps,
        "row_steps_branched": units * shared + units * levels * (steps - shared),
        "row_steps_unbranched": units * levels * steps,
        "identical": identical,
        "auc": round(a.auc, 4), "auc_se": round(a.auc_se, 4),
        "unbranched_auc": round(b.auc, 4),
        "metric_version": cfg.metric_version,
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    return measure(args.design, args.policy, args.goals, args.rounds, args.threads)
