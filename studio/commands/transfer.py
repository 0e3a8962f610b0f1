"""`studio transfer`: move a policy from one design to another through stepping stones."""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys

from studio.errors import StudioError
from studio.learn.budgets import BUDGETS
from studio.progress import Progress
from studio.search.transfer import TUNE_ROWS, TransferConfig


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    p = sub.add_parser("transfer", help=help_text, description=help_text)
    p.add_argument("--from", dest="source", required=True, help="source preset or design JSON")
    p.add_argument("--to", dest="target", required=True, help="target preset or design JSON")
    p.add_argument("--out", required=True, help="folder for stone policies + records")
    p.add_argument("--policy",
                   help="source policy (default: the shipped expert of a preset source)")
    d = TransferConfig()
    p.add_argument("--xi", type=float, default=d.xi,
                   help=f"normalized stone spacing (default {d.xi:g})")
    p.add_argument("--q", type=float, default=d.q,
                   help=f"pass threshold, M in %% (default {d.q:g})")
    p.add_argument("--q-frac", type=float, default=None, metavar="F",
                   help="pass threshold relative to the source instead: a stone passes at "
                        "F x the source's M, scored first at the same goals (replaces --q)")
    p.add_argument("--tune-margin", type=float, default=None, metavar="POINTS",
                   help="fine-tune a stone only when its M is at most POINTS below the "
                        "threshold; further below it fails at once (default: fine-tune "
                        "every stone below it)")
    p.add_argument("--tune-rows", default=d.tune_rows, choices=TUNE_ROWS,
                   help="where a stone's fine-tuning puts its env rows: all (every "
                        "instance) or gate (a gated policy's gate-on instances; a gate with "
                        f"nothing on is not fine-tuned); default {d.tune_rows}")
    p.add_argument("--budget", default=d.stone_budget, choices=tuple(BUDGETS),
                   help=f"fine-tuning budget per stone (default {d.stone_budget})")
    p.add_argument("--goals", type=int, default=d.eval_goals,
                   help=f"goals per level when scoring a stone (default {d.eval_goals})")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from studio.atomic import write_bytes_atomic
    from studio.commands.paths import path_arg

    args.out, args.policy = path_arg(args.out, "--out"), path_arg(args.policy, "--policy")
    from studio.design import PRESETS, resolve_design
    from studio.policies.experts import POLICY_DIR
    from studio.search.transfer import records_json, transfer

    source, target = resolve_design(args.source), resolve_design(args.target)
    if args.budget not in BUDGETS:
        raise StudioError(f"--budget {args.budget!r} is unknown; allowed: {', '.join(BUDGETS)}")
    policy = args.policy
    if policy is None:
        if args.source not in PRESETS or not (POLICY_DIR / f"{args.source}.pt").exists():
            raise StudioError(f"no shipped expert for {args.source!r} in {POLICY_DIR}; "
                              f"give --policy FILE")
        policy = POLICY_DIR / f"{args.source}.pt"
    config = TransferConfig(xi=args.xi, q=args.q, q_frac=args.q_frac,
                            tune_margin=args.tune_margin, tune_rows=args.tune_rows,
                            stone_budget=args.budget,
                            eval_goals=args.goals)
    stop = {"flag": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(flag=True))
    signal.signal(signal.SIGINT, lambda *_: stop.update(flag=True))

    def progress(p: Progress) -> None:
        rec = p.result
        mark = "pass" if rec.passed else "fail"
        tuned = f"fine-tuned {rec.env_steps} steps" if rec.fine_tuned else "no fine-tuning"
        print(f"stone {rec.index}/{p.total}: M {rec.auc:.1f} % ({mark} at q "
              f"{rec.q:.1f}), {tuned}, "
              f"{rec.distance_to_target:.3f} to go, {rec.wall_s:.0f} s", file=sys.stderr)

    created = [f for f in (args.out, *args.out.parents) if not f.exists()]
    try:
        records = transfer(source, policy, target, args.out, config, progress_fn=progress,
                           should_stop=lambda: stop["flag"])
    except BaseException:
        for folder in created:  # deepest first: the folders made for --out, if still empty
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
    doc = {"source": source.to_json(), "target": target.to_json(), "config": vars(config),
           "stones": records_json(records)}
    path = write_bytes_atomic(args.out / "transfer.json", (json.dumps(doc, indent=2) + "\n")
                              .encode())
    print(f"wrote {path}", file=sys.stderr)
    return 0
