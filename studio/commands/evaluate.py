"""`studio evaluate`: score a design's policy on the benchmark (AUC of success vs force)."""

from __future__ import annotations

import argparse
import json
import sys

from studio.errors import SimError
from studio.model.actuation import ACTUATIONS
from studio.progress import Progress
from studio.task.spaces import LEVELS

__all__ = ["add_parser", "parse_forces", "run"]


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    p = sub.add_parser("evaluate", help=help_text, description=help_text)
    p.add_argument("--design", default="v5", help="preset (v3, v5, v6, v7) or design JSON file")
    p.add_argument("--policy", default="auto",
                   help="checkpoint file, 'none' (hold the hand still), 'scripted', or 'auto' "
                        "(default: the shipped expert of a preset design, else scripted)")
    p.add_argument("--level", default="grasp", choices=LEVELS,
                   help="task level (default grasp)")
    p.add_argument("--actuation", default="joint", choices=ACTUATIONS,
                   help="hand actuation of the policy (default joint)")
    p.add_argument("--object", action="append", metavar="NAME",
                   help="evaluate only this object (repeatable); default all six")
    p.add_argument("--scale", action="append", type=float, metavar="S",
                   help="evaluate only this scale (repeatable): 0.75, 1 or 1.25")
    p.add_argument("--goals", type=int, default=None,
                   help="episodes per instance and force level (default 8)")
    p.add_argument("--forces", default="11", metavar="K|F0,F1,...",
                   help="number of even force levels from 0 to 1 N, or a list of forces [N]")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    p.add_argument("--threads", type=int, default=None, help="physics threads (default: all)")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def parse_forces(text: str) -> list[float]:
    """`K` -> K even levels over [0, 1] N; `a,b,c` -> that grid (validated by the metric)."""
    from studio.task.auc import check_force_grid, force_grid

    text = text.strip()
    if "," not in text:
        try:
            k = int(text)
        except ValueError:
            raise SimError(f"--forces {text!r} is neither a number of levels nor a list "
                           "of forces like 0,0.5,1") from None
        return force_grid(k).tolist()
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise SimError(f"--forces {text!r}: every entry must be a number [N]") from None
    return check_force_grid(values).tolist()


def run(args: argparse.Namespace) -> int:
    from studio.design import resolve_design
    from studio.policies.factory import make_policy
    from studio.task.definition import TaskConfig
    from studio.task.env import Task
    from studio.task.metric import DEFAULT_GOALS, evaluate

    forces = parse_forces(args.forces)
    goals = DEFAULT_GOALS if args.goals is None else args.goals
    if goals < 1:
        raise SimError(f"--goals {goals}: need at least 1 episode per instance and force")
    if args.threads is not None and args.threads < 1:
        raise SimError(f"--threads {args.threads}: need at least 1")
    design = resolve_design(args.design)
    from studio.geometry.interference import check_feasible

    check_feasible(design)  # fingers that overlap each other: refused, one line
    config = TaskConfig(level=args.level, actuation=args.actuation)
    task = Task.for_design(design, config, objects=args.object, scales=args.scale)
    if args.policy == "auto":
        from studio.design import PRESETS
        from studio.policies.experts import shipped

        expert = shipped(config.level).get(args.design) if args.design in PRESETS else None
        args.policy = str(expert) if expert is not None else "scripted"
    policy = make_policy(args.policy, task)
    bar = None
    progress = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=None, desc="evaluate", unit="step", file=sys.stderr, disable=None,
                   leave=False)

        def progress(p: Progress) -> None:
            if bar.total != p.total:
                bar.reset(total=p.total)
            bar.n = p.done
            bar.refresh()

    try:
        ev = evaluate(task, policy, forces=forces, goals=goals, seed=args.seed,
                      nthread=args.threads, progress_fn=progress)
    finally:
        if bar is not None:
            bar.close()
    doc = {"design": design.name, "policy": args.policy, **ev.to_json()}
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    n_inst = len(ev.per_instance)
    print(f"design {design.name}, policy {args.policy}, level {ev.level} ({ev.metric_version})")
    print(f"{n_inst} instances x {len(ev.forces)} forces x {ev.goals} goals = "
          f"{ev.episodes} episodes in {ev.wall_s:.1f} s")
    print(f"M = {ev.auc:.2f} %   S(0) = {ev.success_at_zero:.3f}")
    print("per object [%]: " + "  ".join(f"{k} {v:.1f}" for k, v in ev.per_object.items()))
    print("S(F): " + "  ".join(f"{f:g} N {s:.3f}" for f, s in
                               zip(ev.curve["force"], ev.curve["success"], strict=True)))
    return 0
