"""Transfer efficiency: env steps to reach the pool threshold q by transfer against from scratch.

For each target design (default: v6, v7 and `far`, a fixed design 0.4 from v5 along a random
direction of the search's mutation, all at normalized distance >= 0.3 from the source):

- transfer: `studio.search.transfer.transfer` from the source expert through stepping stones
  `xi` apart, each stone evaluated and fine-tuned (the `stone` budget, in full) only when
  below q; its steps are the fine-tuning steps of all stones, counted only when the chain
  reaches the target with M >= q;
- scratch: a fresh policy of the same kind (the same residual network on the target's own
  scripted grasp, the same PPO settings, rows and seed) trained on the target alone, scored
  with the same evaluation (goals, seed) before training and every `check_every` steps, until
  M >= q or `max_steps`.

q is absolute (`--q`, default the search's) or relative (`--q-frac F`: F x the source
expert's own M on the source design, measured first with the same goals and seed), so
that stones must keep a share of what the expert does rather than clear a low bar.

`step_ratio = max(scratch, floor) / max(transfer, floor)` with `floor` one PPO iteration of
the stone budget (18 x 8 rows x 50 steps = 7,200), so a side that needs no training counts as
one iteration; a scratch run that never reaches q gives a lower bound (`scratch_reached`
false). `median_step_ratio` is the median over targets. Each target lists its chain's
`stone_records`: the inherited policy's M at the stone (`zero_shot_auc`), the fine-tuned
one's (`tuned_auc`), the M kept, and the steps.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from studio.design import HandDesign, resolve_design
from studio.progress import terminal_bar
from studio.search.transfer import TransferConfig

__all__ = ["add_arguments", "far_target", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--source", default="v5", help="source design (default v5)")
    parser.add_argument("--policy", help="source expert (default: the shipped one)")
    parser.add_argument("--targets", default="v6,v7,far",
                        help="comma-separated presets, design files or `far` (default v6,v7,far)")
    parser.add_argument("--q", type=float, default=None,
                        help="pool threshold M [%%] (default: the search's SearchConfig.q)")
    parser.add_argument("--q-frac", type=float, default=None, metavar="F",
                        help="relative threshold instead of --q: q = F x the source expert's "
                             "own M on the source design (same goals and seed), so a stone "
                             "must keep that share of the expert's score or be fine-tuned")
    parser.add_argument("--xi", type=float, default=0.2, help="stone spacing (default 0.2)")
    parser.add_argument("--eval-goals", type=int, default=4,
                        help="goals per instance and force level of every evaluation")
    parser.add_argument("--check-every", type=int, default=72_000,
                        help="scratch: training steps between evaluations")
    parser.add_argument("--max-steps", type=int, default=1_500_000,
                        help="scratch: step limit")
    parser.add_argument("--budget", default=TransferConfig().stone_budget,
                        help="fine-tuning budget of a stone")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out-dir", default=None,
                        help="where stone policies go (default: a temporary folder)")


def far_target(source: HandDesign, distance: float = 0.4, seed: int = 7) -> HandDesign:
    """A fixed design `distance` (normalized) from `source`, along the direction of one of
    the search's mutations (uniform in +-theta_M per parameter, rescaled), kept in bounds."""
    from studio.search.operators import clamp, mutate

    x = source.normalized()
    step = mutate(x, 0.2, np.random.default_rng(seed)) - x
    y = clamp(x + distance * step / np.linalg.norm(step))
    return HandDesign.from_normalized(y, fingertip=source.fingertip, name="far")


def run(args: argparse.Namespace) -> dict[str, Any]:
    import tempfile
    import time

    from tqdm import tqdm

    from studio.errors import SimError
    from studio.learn.budgets import BUDGETS
    from studio.learn.threshold import train_to_threshold
    from studio.policies.experts import portable_ref, shipped
    from studio.search.config import SearchConfig
    from studio.search.transfer import transfer

    source = resolve_design(args.source)
    policy = args.policy or shipped().get(args.source)
    if policy is None:
        raise SimError(f"no shipped expert for {args.source!r}; pass --policy FILE")
    q_rule = "absolute"
    source_auc = None
    if args.q_frac is not None:
        if args.q is not None:
            raise SimError("pass --q or --q-frac, not both")
        if not 0.0 < args.q_frac <= 1.0:
            raise SimError(f"--q-frac {args.q_frac!r}: allowed (0, 1], a share of the source "
                           "expert's M")
        from studio.policies.checkpoint import load_policy
        from studio.policies.place import task_for
        from studio.task.metric import evaluate

        task = task_for(source)
        ev = evaluate(task, load_policy(Path(policy), task), goals=args.eval_goals,
                      seed=args.seed)
        source_auc = round(ev.auc, 2)
        q = round(args.q_frac * ev.auc, 2)
        q_rule = f"{args.q_frac:g} x the source expert's own M ({source_auc:g} %)"
    else:
        q = SearchConfig().transfer.q if args.q is None else float(args.q)
    targets = [far_target(source) if t == "far" else resolve_design(t)
               for t in args.targets.split(",")]
    b = BUDGETS[args.budget]
    floor = 18 * b.envs_per_instance * 50
    out_root = Path(args.out_dir or tempfile.mkdtemp(prefix="bench-transfer-"))
    rows = []
    for target in tqdm(targets, desc="targets", unit="design"):
        dist = float(np.linalg.norm(target.normalized() - source.normalized()))
        t0 = time.perf_counter()
        cfg = TransferConfig(xi=args.xi, q=q, stone_budget=args.budget, eval_goals=args.eval_goals,
                             seed=args.seed)
        # each stage's bar stays in the log, with its last message
        with terminal_bar(f"{target.name}: transfer", "stone", messages=True,
                          tty_only=False) as shown:
            recs = transfer(source, policy, target, out_root / target.name, cfg,
                            progress_fn=shown)
        t_wall = time.perf_counter() - t0
        t_steps = sum(r.env_steps for r in recs)
        reached = bool(recs) and recs[-1].passed and recs[-1].distance_to_target < 1e-6
        with terminal_bar(f"{target.name}: scratch to q {q:g} %", messages=True,
                          tty_only=False) as shown:
            scratch = train_to_threshold(target, q, check_every=args.check_every,
                                         max_steps=args.max_steps,
                                         eval_goals=args.eval_goals, seed=args.seed,
                                         envs_per_instance=b.envs_per_instance,
                                         progress_fn=shown)
        ratio = max(scratch.steps, floor) / max(t_steps, floor) if reached else None
        rows.append({
            "target": target.name, "distance": round(dist, 3),
            "transfer_reached": reached, "transfer_steps": int(t_steps),
            "transfer_wall_s": round(t_wall, 1), "stones": len(recs),
            "stones_fine_tuned": sum(r.fine_tuned for r in recs),
            "transfer_auc": round(recs[-1].auc, 2) if recs else None,
            "transfer_auc_se": (round(recs[-1].auc_se, 2) if recs and recs[-1].auc_se
                                is not None else None),
            "scratch_reached": scratch.reached, "scratch_steps": scratch.steps,
            "scratch_wall_s": round(scratch.wall_s, 1),
            "scratch_auc": round(scratch.history[-1]["auc"], 2),
            "scratch_history": scratch.history,
            "step_ratio": None if ratio is None else round(ratio, 2),
            "stone_records": [{"index": r.index,
                               "distance_to_target": round(r.distance_to_target, 3),
                               "zero_shot_auc": _r2(r.zero_shot_auc), "tuned_auc": _r2(r.tuned_auc),
                               "auc": _r2(r.auc), "auc_se": _r2(r.auc_se),
                               "fine_tuned": r.fine_tuned, "passed": r.passed,
                               "env_steps": int(r.env_steps)} for r in recs],
            "parameters": target.parameters(),
        })
    ratios = [r["step_ratio"] for r in rows if r["step_ratio"] is not None]
    from studio.task.definition import TaskConfig

    return {"source": args.source, "policy": portable_ref(policy, Path.cwd()), "q": q,
            "q_rule": q_rule, "source_auc": source_auc,
            "metric_version": TaskConfig().metric_version, "xi": args.xi,
            "eval_goals": args.eval_goals, "stone_budget": args.budget,
            "floor_steps": floor, "check_every": args.check_every,
            "max_steps": args.max_steps, "targets": rows,
            "stones": sum(r["stones"] for r in rows),
            "stones_fine_tuned": sum(r["stones_fine_tuned"] for r in rows),
            "median_step_ratio": round(statistics.median(ratios), 2) if ratios else None}


def _r2(value: float | None) -> float | None:
    return None if value is None else round(float(value), 2)


