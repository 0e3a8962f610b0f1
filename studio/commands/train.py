"""`studio train`: train (or fine-tune, or resume) an expert policy for a design."""

from __future__ import annotations

import argparse
import math
import signal
import sys

from studio.errors import StudioError
from studio.learn.budgets import BUDGETS
from studio.policies.residual import BASES
from studio.progress import Progress
from studio.task.spaces import LEVELS


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    p = sub.add_parser(
        "train", help=help_text, description=help_text,
        epilog="Checkpoints go to OUT.train/ as training runs (state.pt, curve.csv, curve.png); "
               "Ctrl+C or SIGTERM stops at the next iteration and keeps a usable policy. "
               "`studio train --resume OUT.train` continues.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--design", help="preset (v3, v5, v6, v7) or design JSON file")
    src.add_argument("--resume", metavar="DIR", help="continue the training in DIR")
    p.add_argument("--out", help="policy file to write (e.g. policies/v5.pt)")
    p.add_argument("--budget", default="quick", choices=tuple(BUDGETS),
                   help="training budget (default quick: "
                        f"{BUDGETS['quick'].total_steps / 1e6:g}M steps; standard "
                        f"{BUDGETS['standard'].total_steps / 1e6:g}M)")
    p.add_argument("--init", help="policy file to fine-tune from")
    p.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    p.add_argument("--base", default="scripted",  # checked by check_base: one clear line
                   help=f"controller the policy learns a residual of ({', '.join(BASES)}): "
                        "scripted (default; the design's scripted grasp) or none (the network "
                        "acts alone)")
    p.add_argument("--level", default="grasp",  # checked by TaskConfig: one clear line
                   help=f"task level: {', '.join(LEVELS)} (default grasp)")
    p.add_argument("--no-gate", action="store_true",
                   help="a residual policy that finished is gated by default (`studio gate`: "
                        "its correction kept only on the instances where validation episodes "
                        "show it beats its base); this skips that")
    p.add_argument("--focus", action="store_true",
                   help="a new residual spends more of its env rows on the instances its "
                        "script fails (at level poses: on the instance and goal pose cells; "
                        "measured on a short pre-evaluation of the script); the total rows "
                        "and steps stay the budget's")
    p.add_argument("--choose-grasps", action="store_true",
                   help="a new residual first chooses its script's grasps from episodes "
                        "(studio.learn.grasp_choice: a candidate replaces the planner's pick "
                        "on an instance only where it wins by > 2 paired SE) and trains on "
                        "that script")
    p.add_argument("--hand-noise", type=float, default=None, metavar="F",
                   help="a new residual's initial exploration noise on the hand's actions, a "
                        "fraction of each joint's range (default 0.01; the mount's stays "
                        "0.03)")
    p.add_argument("--gate-goals", type=int, default=None, metavar="G",
                   help="validation goals per instance and force level of the gate (default "
                        "that of `studio gate`)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from studio.commands.paths import path_arg

    for flag in ("out", "resume", "init"):
        setattr(args, flag, path_arg(getattr(args, flag), f"--{flag}"))
    if args.gate_goals is not None and args.gate_goals < 2:  # refused before training, not after
        raise StudioError(f"--gate-goals {args.gate_goals}: the gate needs at least 2 goals "
                          f"(a paired SE over goal indices)")

    from studio.design import resolve_design
    from studio.learn.trainer import resume, train_design

    stop = {"flag": False}

    def _stop(*_: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    bars: list[tqdm] = []  # made at the first iteration: an early refusal prints one line

    def progress(p: Progress) -> None:
        m = p.metrics
        if not bars:
            bars.append(tqdm(total=p.total, unit="step", unit_scale=True, file=sys.stderr,
                             dynamic_ncols=True))
        bar = bars[0]
        bar.n = p.done
        sr = m["charts/success_rate"]
        bar.set_postfix(success=f"{sr:.2f}" if math.isfinite(sr) else "-",
                        ret=f"{m['charts/episodic_return']:.2f}", refresh=False)
        bar.refresh()

    if args.resume is not None:
        from studio.learn.trainer import read_train_config

        cfg = args.resume / "config.json"
        if not cfg.exists():
            raise StudioError(f"--resume {str(args.resume)!r} is not a training folder "
                              f"(no config.json)")
        read_train_config(args.resume)  # a damaged config is one line, before anything runs
        result = resume(args.resume, progress_fn=progress, should_stop=lambda: stop["flag"])
    else:
        if args.out is None:
            raise StudioError("--design needs --out FILE (the policy to write)")
        if args.budget not in BUDGETS:
            raise StudioError(f"--budget {args.budget!r} is unknown; allowed: "
                              f"{', '.join(BUDGETS)}")
        design = resolve_design(args.design)
        noise = _noise(args)
        choice = _choose(design, args) if args.choose_grasps else None
        result = train_design(design, args.out, args.budget, init=args.init, seed=args.seed,
                              progress_fn=progress, should_stop=lambda: stop["flag"],
                              base=args.base, level=args.level, focus=args.focus,
                              grasp_choice=choice, noise=noise)
    for bar in bars:
        bar.close()
    state = "stopped" if stop["flag"] else "finished"
    print(f"{state} after {result.steps} steps in {result.wall_s:.0f} s; policy "
          f"{result.policy_path}; curve {result.folder / 'curve.png'}", file=sys.stderr)
    if not stop["flag"] and not args.no_gate:
        _gate(result, args.gate_goals)
    return 0


def _noise(args: argparse.Namespace) -> dict[str, float] | None:
    """--hand-noise as a RESIDUAL_INIT_STD override (one clear error when out of range)."""
    import math

    if args.hand_noise is None:
        return None
    if not (math.isfinite(args.hand_noise) and 0.0 < args.hand_noise <= 1.0):
        raise StudioError(f"--hand-noise {args.hand_noise:g}: must be a fraction of the joint "
                          f"range in (0, 1]")
    if args.init is not None or args.base != "scripted":
        raise StudioError("--hand-noise is for a new residual (--base scripted, no --init): a "
                          "fine-tuning keeps its init's noise")
    return {"hand": float(args.hand_noise)}


def _choose(design, args: argparse.Namespace) -> dict:
    """The grasp choice of a new residual (studio.learn.grasp_choice), with a progress bar."""
    from studio.commands.bars import step_bar
    from studio.learn.grasp_choice import select_grasps
    from studio.policies.place import task_for
    from studio.policies.residual import check_base
    from studio.task.definition import TaskConfig

    if args.init is not None:
        raise StudioError("--choose-grasps is for a new residual: a fine-tuning (--init) "
                          "keeps the grasp choice of the policy it starts from")
    if check_base(args.base) == "none":
        raise StudioError("--choose-grasps needs a script to choose for: --base scripted")
    task = task_for(design, TaskConfig(level=args.level))
    with step_bar("grasp choice") as progress:
        record = select_grasps(task, progress_fn=progress)
    chosen = record["choice"]
    print(f"grasp choice: {len(chosen)} of {len(record['per_cell'])} cells replace the "
          f"planner's pick ({', '.join(f'{k}: {v}' for k, v in chosen.items()) or 'none'}); "
          f"script M {record['auc_planner']:.1f} -> {record['auc_chosen']:.1f} at seed "
          f"{record['seed']}", file=sys.stderr)
    return record


def _gate(result, goals: int | None) -> None:
    """Gate a finished residual policy in place (studio.learn.gate), with a progress bar."""
    from studio.commands.bars import step_bar
    from studio.design import HandDesign
    from studio.learn.gate import gate_policy, select_gate
    from studio.learn.trainer import read_train_config
    from studio.policies.place import task_for
    from studio.task.definition import TaskConfig

    meta = read_train_config(result.folder)
    if meta.get("base", "none") == "none":
        return
    design = HandDesign.from_json(meta["design"], source=str(result.folder / "config.json"))
    task = task_for(design, TaskConfig(level=str(meta.get("level", "grasp"))))
    with step_bar("gate") as progress:
        gate = select_gate(task, result.policy_path, progress_fn=progress,
                           **({} if goals is None else {"goals": goals}))
    gate_policy(result.policy_path, gate)
    from studio.commands.gate import gate_rows

    rows, unit = gate_rows(gate)
    print(f"gated: correction on for {len(gate['on'])} of {len(rows)} "
          f"{unit}s ({', '.join(gate['on']) or 'none'}); ungated M {gate['auc_residual']:.1f} "
          f"vs base {gate['auc_base']:.1f} at seed {gate['seed']} (`studio gate` prints the "
          f"table)", file=sys.stderr)
