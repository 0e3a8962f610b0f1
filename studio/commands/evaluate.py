"""`studio evaluate`: score a design's policy on the benchmark (AUC of success vs force)."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING, Any

from studio.commands.json_output import print_json
from studio.errors import SimError
from studio.model.actuation import ACTUATIONS
from studio.task.poses import POSES
from studio.task.spaces import LEVELS

if TYPE_CHECKING:
    from studio.design import HandDesign
    from studio.task.definition import TaskConfig
    from studio.task.metric import Evaluation

__all__ = ["add_parser", "add_task_arguments", "evaluate_design", "parse_forces", "run",
           "task_config"]


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    p = sub.add_parser("evaluate", help=help_text, description=help_text)
    p.add_argument("--design", default="v5", help="preset (v3, v5, v6, v7) or design JSON file")
    add_task_arguments(p)
    p.add_argument("--against", default=None, metavar="POLICY",
                   help="also score POLICY (same forms as --policy, e.g. 'scripted') on the "
                        "same design and episodes, and print the paired difference "
                        "M(policy) - M(POLICY) with its SE, per instance too")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def add_task_arguments(p: argparse.ArgumentParser) -> None:
    """The options `studio evaluate` and `studio compare` share (policy, task, episodes)."""
    from studio.task.definition import ABLATIONS, FORCE_LEVELS, FORCE_MAX_N, FORCE_ONSET_S
    from studio.task.metric import DEFAULT_GOALS

    p.add_argument("--policy", default="auto",
                   help="checkpoint file, 'none' (hold the hand still), 'scripted', or 'auto' "
                        "(default: the shipped expert of a preset design when it was trained "
                        "under the current metric, else scripted)")
    p.add_argument("--level", default="grasp", choices=LEVELS,
                   help="task level (default grasp; 'poses': the paper's named goal poses)")
    p.add_argument("--pose", default=None, choices=POSES,
                   help="level poses only: every episode takes this goal pose (default: the "
                        "four in turn, with a per-pose table)")
    p.add_argument("--actuation", default="joint", choices=ACTUATIONS,
                   help="hand actuation of the policy (default joint)")
    p.add_argument("--object", action="append", metavar="NAME",
                   help="evaluate only this object (repeatable); default all six")
    p.add_argument("--scale", action="append", type=float, metavar="S",
                   help="evaluate only this scale (repeatable): 0.75, 1 or 1.25")
    p.add_argument("--goals", type=int, default=None,
                   help=f"episodes per instance and force level (default {DEFAULT_GOALS})")
    p.add_argument("--force-max", type=float, default=FORCE_MAX_N, metavar="N",
                   help=f"largest external force [N] (default {FORCE_MAX_N:g}; the paper's "
                        "range is --force-max 1 --forces 11)")
    p.add_argument("--forces", default=str(FORCE_LEVELS), metavar="K|F0,F1,...",
                   help=f"number of even force levels from 0 to --force-max (default "
                        f"{FORCE_LEVELS}), or a list of forces [N] ending at it")
    p.add_argument("--exact", action="store_true",
                   help="simulate every force level of every goal (default: the end levels "
                        "first, the levels between by bisection where outcomes are monotone)")
    p.add_argument("--force-onset", type=float, default=FORCE_ONSET_S, metavar="S",
                   help=f"time the external force switches on [s] (default {FORCE_ONSET_S:g}; "
                        "0 = the paper's literal reading, the force from the first step)")
    p.add_argument("--ablate", action="append", choices=ABLATIONS, default=None,
                   help="diagnostic: 'thumb' turns off the thumb's collisions (recorded in the "
                        "output and the metric version)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    p.add_argument("--threads", type=int, default=None, help="physics threads (default: all)")


def task_config(args: argparse.Namespace) -> TaskConfig:
    """The TaskConfig of the parsed task options (validated there)."""
    from studio.task.definition import TaskConfig

    levels, _ = _levels(args.forces, float(args.force_max))
    return TaskConfig(level=args.level, actuation=args.actuation,
                      pose=getattr(args, "pose", None),
                      force_onset_s=float(args.force_onset),
                      force_max=float(args.force_max), force_levels=levels,
                      ablate=tuple(sorted(set(args.ablate or ()))))


def _levels(text: str, force_max: float) -> tuple[int, list[float]]:
    """(levels, grid [N]) of a `--forces` value under `--force-max`."""
    grid = parse_forces(text, force_max)
    if grid[-1] != force_max:
        raise SimError(f"--forces {text!r} ends at {grid[-1]:g} N; the force range is 0 to "
                       f"--force-max {force_max:g} N: end the list there or set --force-max")
    return len(grid), grid


def parse_forces(text: str, force_max: float | None = None) -> list[float]:
    """`K` -> K even levels over [0, force_max] N (default the metric's); `a,b,c` -> that grid
    (validated by the metric)."""
    from studio.task.auc import check_force_grid, force_grid
    from studio.task.definition import FORCE_MAX_N

    text = text.strip()
    if "," not in text:
        try:
            k = int(text)
        except ValueError:
            raise SimError(f"--forces {text!r} is neither a number of levels nor a list "
                           "of forces like 0,15,30") from None
        return force_grid(k, FORCE_MAX_N if force_max is None else force_max).tolist()
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise SimError(f"--forces {text!r}: every entry must be a number [N]") from None
    return check_force_grid(values).tolist()


def evaluate_design(args: argparse.Namespace, design_ref: str, desc: str = "evaluate"
                    ) -> tuple[HandDesign, str, Evaluation]:
    """Build the task of `design_ref` from the parsed options and evaluate it; returns
    (design, policy reference, Evaluation)."""
    from studio.design import resolve_design
    from studio.policies.factory import make_policy
    from studio.task.metric import DEFAULT_GOALS, evaluate

    if not (0 < args.force_max <= 1000):
        raise SimError(f"--force-max {args.force_max:g}: must be a force in (0, 1000] N")
    _, forces = _levels(args.forces, float(args.force_max))
    goals = DEFAULT_GOALS if args.goals is None else args.goals
    if goals < 1:
        raise SimError(f"--goals {goals}: need at least 1 episode per instance and force")
    if args.threads is not None and args.threads < 1:
        raise SimError(f"--threads {args.threads}: need at least 1")
    design = resolve_design(design_ref)
    from studio.geometry.interference import check_feasible

    check_feasible(design)  # fingers that overlap each other: refused, one line
    config = task_config(args)
    from studio.policies.place import task_for

    task = task_for(design, config, objects=args.object, scales=args.scale)
    policy_ref = args.policy
    if policy_ref == "auto":
        from studio.design import PRESETS
        from studio.policies.experts import expert_metric_version, is_current, shipped

        expert = shipped(config.level).get(design_ref) if design_ref in PRESETS else None
        if expert is not None and not is_current(expert, config.level):
            print(f"note: the shipped {design_ref} expert was trained under "
                  f"{expert_metric_version(expert) or 'grasp-v1'}, not {config.metric_version}; "
                  f"scoring the scripted grasp (--policy {expert} scores the expert anyway)",
                  file=sys.stderr)
            expert = None
        policy_ref = str(expert) if expert is not None else "scripted"
    policy = make_policy(policy_ref, task)
    gate = getattr(policy, "gate", None)
    if gate and int(gate.get("seed", -1)) == args.seed:
        print(f"warning: {policy_ref}'s gate was chosen on the episodes of seed {args.seed}; "
              f"its score there is biased upward: use another --seed", file=sys.stderr)
    from studio.commands.bars import step_bar

    with step_bar(desc, not args.no_progress) as progress:
        ev = evaluate(task, policy, forces=forces, goals=goals, seed=args.seed,
                      nthread=args.threads, exact=bool(getattr(args, "exact", False)),
                      progress_fn=progress)
    return design, policy_ref, ev


def run(args: argparse.Namespace) -> int:
    design, args.policy, ev = evaluate_design(args, args.design)
    doc = {"design": design.name, "policy": args.policy, **ev.to_json()}
    against: dict[str, Any] | None = None
    if args.against is not None:
        from studio.task.metric import paired_difference

        base_args = argparse.Namespace(**{**vars(args), "policy": args.against})
        _, against_ref, base = evaluate_design(base_args, args.design, desc="against")
        paired = paired_difference(base, ev)
        per_instance = {k: round(ev.per_instance[k] - base.per_instance[k], 2)
                        for k in ev.per_instance}
        base_doc = base.to_json()
        against = {"policy": against_ref, "auc": round(base.auc, 4),
                   "auc_se": round(base.auc_se, 4), "paired": paired,
                   "per_instance_diff": per_instance,
                   **{k: base_doc[k] for k in ("success_at_zero", "per_object",
                                               "per_instance", "curve")}}
        doc["against"] = against
    if args.json:
        print_json(args, doc)
        return 0
    n_inst = len(ev.per_instance)
    print(f"design {design.name}, policy {args.policy}, level {ev.level} ({ev.metric_version})")
    print(f"{n_inst} instances x {len(ev.forces)} forces x {ev.goals} goals = "
          f"{ev.episodes} episodes in {ev.wall_s:.1f} s")
    print(f"M = {ev.auc:.2f} +- {ev.auc_se:.2f} % (SE over goals)   "
          f"S(0) = {ev.success_at_zero:.3f}   M - 100 S(0) = "
          f"{ev.auc - 100 * ev.success_at_zero:+.1f}")
    how = "every level simulated" if ev.exact else "end levels, then bisection"
    print(f"force sweep: {how}; {ev.simulated} of {ev.episodes} episodes simulated"
          + (f", {ev.non_monotone} goal cells not monotone in the force"
             if ev.non_monotone else ""))
    if ev.ablate:
        print(f"ablated (diagnostic, not a score of the design): {', '.join(ev.ablate)}")
    print("per object [%]: " + "  ".join(f"{k} {v:.1f}" for k, v in ev.per_object.items()))
    curve = list(zip(ev.curve["force"], ev.curve["success"], strict=True))
    step = max(1, (len(curve) - 1) // 10)  # about 11 points of a finer grid
    shown = curve[::step] if (len(curve) - 1) % step == 0 else [*curve[::step], curve[-1]]
    print("S(F): " + "  ".join(f"{f:g} N {s:.3f}" for f, s in shown))
    if ev.per_pose:
        from studio.task.poses import POSE_LABELS

        print("per goal pose:    M [%]         S(0)   episodes")
        for name, row in ev.per_pose.items():
            se = row["auc_se"]
            print(f"  {POSE_LABELS[name]:<12} {row['auc']:6.2f} +- "
                  f"{se if se is not None else float('nan'):5.2f}  {row['success_at_zero']:.3f}"
                  f"  {row['episodes']:>8}")
    if against is not None:
        d = against["paired"]
        se = d["diff_se"]
        print(f"against {against['policy']}: M = {against['auc']:.2f} +- "
              f"{against['auc_se']:.2f} %; paired M(policy) - M(against) = {d['diff']:+.2f}"
              f" +- {se if se is not None else float('nan'):.2f} (SE over {d['goals']} goals)")
        moved = {k: v for k, v in against["per_instance_diff"].items() if v != 0}
        print("per instance, policy - against [points]: " + (
            "  ".join(f"{k} {v:+.1f}" for k, v in moved.items()) if moved else "no change"))
    return 0
