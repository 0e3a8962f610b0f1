"""`studio gate`: validate a residual policy's correction per instance and keep it where it
helps (studio.learn.gate)."""

from __future__ import annotations

import argparse

from studio.commands.json_output import print_json
from studio.errors import SimError
from studio.task.spaces import LEVELS


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    from studio.learn.gate import GATE_CELL_GOALS, GATE_GOALS, GATE_MARGIN_SE, GATE_SEED

    p = sub.add_parser(
        "gate", help=help_text, description=help_text,
        epilog="Scores the ungated residual and its base on the same validation episodes "
               f"(seed {GATE_SEED}); the correction acts on an instance only where it beats "
               "the base by more than --margin paired SE. Measure the gated policy at another "
               "seed: `studio evaluate --policy OUT --against scripted` (default seed 0).")
    p.add_argument("--design", required=True, help="preset (v3, v5, v6, v7) or design JSON "
                                                    "file the policy runs on")
    p.add_argument("--policy", required=True, help="residual policy file (from studio train)")
    p.add_argument("--out", default=None,
                   help="gated policy file to write (default: rewrite --policy in place)")
    p.add_argument("--level", default="grasp", choices=LEVELS, help="task level (default grasp)")
    p.add_argument("--goals", type=int, default=None,
                   help=f"validation goals per instance and force level (default {GATE_GOALS}; "
                        f"{GATE_CELL_GOALS} at level poses, where the gate decides per "
                        "instance and goal pose)")
    p.add_argument("--seed", type=int, default=GATE_SEED,
                   help=f"validation episode seed (default {GATE_SEED}; not a report's seed)")
    p.add_argument("--margin", type=float, default=GATE_MARGIN_SE,
                   help=f"paired SE the correction must win by (default {GATE_MARGIN_SE:g})")
    p.add_argument("--json", action="store_true", help="print the gate record as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from studio.commands.bars import step_bar
    from studio.commands.paths import path_arg
    from studio.design import resolve_design
    from studio.learn.gate import gate_policy, select_gate
    from studio.policies.place import task_for
    from studio.task.definition import TaskConfig

    policy, out = path_arg(args.policy, "--policy"), path_arg(args.out, "--out")
    assert policy is not None
    if not policy.is_file():
        raise SimError(f"--policy {str(policy)!r} does not exist or is not a file")
    design = resolve_design(args.design)
    task = task_for(design, TaskConfig(level=args.level))
    with step_bar("gate", not args.no_progress) as progress:
        gate = select_gate(task, policy, goals=args.goals, seed=args.seed,
                           margin_se=args.margin, progress_fn=progress)
    written = gate_policy(policy, gate, out)
    if args.json:
        print_json(args, {"design": design.name, "policy": str(written), **gate})
        return 0
    print(f"design {design.name}, policy {policy} -> {written} ({gate['metric_version']})")
    print(f"validation: seed {gate['seed']}, {gate['goals']} goals; ungated M "
          f"{gate['auc_residual']:.2f} vs base {gate['auc_base']:.2f}")
    rows, unit = gate_rows(gate)
    print(f"{unit:<24} {'residual':>9} {'base':>7} {'diff':>7} {'SE':>6}  gate")
    for name, row in rows.items():
        mark = "on" if name in gate["on"] else "-"
        print(f"{name:<24} {row['residual']:9.1f} {row['base']:7.1f} {row['diff']:+7.1f} "
              f"{row['diff_se']:6.1f}  {mark}")
    print(f"correction on for {len(gate['on'])} of {len(rows)} {unit}s"
          f" (margin {gate['margin_se']:g} SE)")
    return 0


def gate_rows(gate: dict) -> tuple[dict, str]:
    """A gate record's table and what its rows are: (`per_cell`, "cell") at level poses,
    else (`per_instance`, "instance")."""
    if "per_cell" in gate:
        return gate["per_cell"], "cell"
    return gate["per_instance"], "instance"
