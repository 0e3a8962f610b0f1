"""`studio compare A B`: the paired difference of M between two designs, M(B) - M(A), with its
standard error over goal indices (both designs run the same starts, goals and force
directions at a seed)."""

from __future__ import annotations

import argparse

from studio.commands.evaluate import add_task_arguments, evaluate_design
from studio.commands.json_output import print_json

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    p = sub.add_parser("compare", help=help_text, description=help_text)
    p.add_argument("a", metavar="A", help="first design: preset (v3, v5, v6, v7) or JSON file")
    p.add_argument("b", metavar="B", help="second design: preset or design JSON file")
    add_task_arguments(p)
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from studio.task.metric import paired_difference

    design_a, policy_a, ev_a = evaluate_design(args, args.a, "compare A")
    design_b, policy_b, ev_b = evaluate_design(args, args.b, "compare B")
    pair = paired_difference(ev_a, ev_b)
    doc = {"a": design_a.name, "b": design_b.name, **pair,
           "policy_a": policy_a, "policy_b": policy_b,
           "auc_se_a": ev_a.to_json()["auc_se"], "auc_se_b": ev_b.to_json()["auc_se"],
           "metric_version": ev_a.metric_version, "seed": ev_a.seed,
           "wall_s": round(ev_a.wall_s + ev_b.wall_s, 3)}
    if args.json:
        print_json(args, doc)
        return 0
    se = doc["diff_se"]
    print(f"A = {doc['a']} (policy {policy_a}): M = {ev_a.auc:.2f} +- {ev_a.auc_se:.2f} %")
    print(f"B = {doc['b']} (policy {policy_b}): M = {ev_b.auc:.2f} +- {ev_b.auc_se:.2f} %")
    if se is None:
        print(f"M(B) - M(A) = {doc['diff']:+.2f} points (one goal: no standard error)")
    else:
        z = doc["diff"] / se if se > 0 else float("inf") if doc["diff"] else 0.0
        print(f"M(B) - M(A) = {doc['diff']:+.2f} +- {se:.2f} points (paired SE over "
              f"{doc['goals']} goals; {z:+.1f} SE)")
    print(f"{doc['episodes']} episodes per design, seed {doc['seed']}, {doc['metric_version']}")
    return 0
