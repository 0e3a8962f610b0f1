"""`studio search`: run, resume or start in the background a co-design search (Algorithm 1)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from studio.commands.json_output import print_json
from studio.errors import SearchError
from studio.progress import Progress
from studio.search.config import DEFAULT_BUDGET, EXECUTORS, SEARCH_BUDGETS, budget_summary
from studio.search.runner import START_WAIT_S

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    p = sub.add_parser(
        "search", help=help_text, description=help_text,
        epilog="The run lives in --run-dir (run.sqlite, policies/, config.json, run.log). "
               "Ctrl+C or SIGTERM stops it at a stone boundary and marks it stopped; "
               "`studio search --run-dir DIR --resume` continues it. Watch it with "
               "`studio runs show DIR`.")
    p.add_argument("--run-dir", required=True, help="the run folder")
    p.add_argument("--config", help="search config JSON (SearchConfig fields)")
    sizes = ", ".join(f"{name} ({budget_summary(name)})" for name in SEARCH_BUDGETS
                      ).replace("%", "%%")  # argparse formats help with %
    p.add_argument("--budget", choices=tuple(SEARCH_BUDGETS),
                   help=f"named config the --config file's keys apply to (default "
                        f"{DEFAULT_BUDGET}): {sizes}")
    p.add_argument("--algorithm", choices=("ga", "bo"),
                   help="who proposes candidates (config field algorithm): ga, the paper's "
                        "genetic algorithm (default), or bo, Gaussian-process Bayesian "
                        "optimization with the fingers' overlap as a constraint")
    p.add_argument("--candidates", type=int, metavar="N",
                   help="candidates to sample (config field N)")
    p.add_argument("--top-k", type=int, metavar="K",
                   help="designs confirmed at the reporting goal count before they rank in "
                        "the top K (config field confirm_top; 0: none)")
    p.add_argument("--confirm-goals", type=int, metavar="G",
                   help="goals per instance and force of a confirmation (config field "
                        "confirm_goals)")
    p.add_argument("--validate", type=int, metavar="V",
                   help="best confirmed designs re-scored on held-out episodes when the run "
                        "ends (config field validate_top; 0: none)")
    p.add_argument("--tune-margin", metavar="POINTS",
                   help="fine-tune a stone only when it is at most this many points below "
                        "its q (config field tune_margin; 'none': every stone below q)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --run-dir with its stored config")
    p.add_argument("--executor", choices=EXECUTORS,
                   help="where chains run (default: the config's, local)")
    p.add_argument("--workers", type=int, help="chains at once (default: the config's, 2)")
    p.add_argument("--address", help="Ray cluster address for --executor ray")
    p.add_argument("--background", action="store_true",
                   help="start the run as a detached process and return (log: DIR/run.log)")
    p.add_argument("--json", action="store_true", help="print the final summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from studio.commands.paths import path_arg
    from studio.search.store import damaged_store_errors

    args.run_dir = path_arg(args.run_dir, "--run-dir")
    args.config = path_arg(args.config, "--config")

    with damaged_store_errors(args.run_dir):
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    from studio.search.config import SearchConfig, load_config

    if args.workers is not None and args.workers < 1:
        raise SearchError(f"--workers {args.workers}; must be >= 1")
    overrides: dict[str, Any] = {"executor": args.executor, "workers": args.workers,
                                 "address": args.address}
    fields = _field_flags(args)
    config = None
    if args.resume:
        given = [flag for flag, value in (("--config", args.config), ("--budget", args.budget))
                 if value is not None] + list(fields)
        if given:
            raise SearchError(f"--resume keeps the run's stored config; drop "
                              f"{', '.join(given)}")
    else:
        config = SearchConfig.for_budget(args.budget or DEFAULT_BUDGET)
        if args.config is not None:
            config = load_config(args.config, base=config)
        for flag, (name, value) in fields.items():  # the flags apply over the config file
            try:
                config = config.with_fields(**{name: value})
            except SearchError as exc:
                raise SearchError(f"{flag} {_shown(value)}: {exc}") from None
    if args.background:
        from studio.search.runner import LOG_FILE, start_run

        # Wait until the run process holds the run's lock: a refused start (another process
        # runs the folder) is reported here, not only in its log.
        proc = start_run(args.run_dir, config, resume=args.resume, wait_s=START_WAIT_S,
                         **overrides)
        print(f"run {args.run_dir} started as pid {proc.pid}; log {args.run_dir / LOG_FILE}",
              file=sys.stderr)
        return 0
    from studio.search.runner import run_foreground

    bar = _Progress(config.N if config is not None else None)
    try:
        summary = run_foreground(args.run_dir, config, resume=args.resume,
                                 progress_fn=bar.update, **overrides)
    finally:
        bar.close()
    best = summary["best"]
    line = (f"run {args.run_dir} {summary['status']}: {summary['designs_evaluated']} designs "
            f"evaluated, pool {summary['pool_size']}")
    if best is not None:
        line += (f", best M {best['score']:.2f} % "
                 f"{'confirmed' if best['confirmed'] else 'screened'} (design #{best['id']})")
    print(line, file=sys.stderr)
    if args.json:
        print_json(args, summary)
    return 0


_FIELD_FLAGS = {"--algorithm": "algorithm", "--candidates": "N", "--top-k": "confirm_top",
                "--confirm-goals": "confirm_goals",
                "--validate": "validate_top", "--tune-margin": "tune_margin"}
"""Flag -> the SearchConfig field it sets, by its JSON name."""


def _field_flags(args: argparse.Namespace) -> dict[str, tuple[str, Any]]:
    """The config fields given as flags: flag -> (field, value); --tune-margin parsed to a
    number or None ('none')."""
    out: dict[str, tuple[str, Any]] = {}
    for flag, name in _FIELD_FLAGS.items():
        value = getattr(args, flag[2:].replace("-", "_"))
        if value is None:
            continue
        if flag == "--tune-margin":
            value = _margin(value)
        out[flag] = (name, value)
    return out


def _margin(text: str) -> float | None:
    import math

    if text.strip().lower() in ("none", "null"):
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise SearchError(f"--tune-margin {text!r}: expected points of M in [0, 100] or "
                          f"'none' (fine-tune every stone below q)")
    return value


def _shown(value: Any) -> str:
    return "none" if value is None else f"{value:g}" if isinstance(value, float) else str(value)


class _Progress:
    """A tqdm bar over candidates (with a wall budget: over its seconds) on a terminal; one
    line per result otherwise (logs)."""

    def __init__(self, total: int | None) -> None:
        self.tty = sys.stderr.isatty()
        self.bar: Any = None
        self.total = total

    def update(self, p: Progress) -> None:
        pool = int(p.metrics.get("search/pool_size", 0))
        best = p.metrics.get("search/best_auc")
        if not self.tty:
            where = (f"{p.done / 60:.1f}/{p.total / 60:.0f} min" if p.unit == "seconds"
                     else f"{p.done}/{p.total}")
            print(f"[{where}] {p.message}; pool {pool}, best {_m(best)}",
                  file=sys.stderr, flush=True)
            return
        if self.bar is None:
            from tqdm import tqdm

            # a wall budget (`wall_s`) counts seconds of the run's working time
            self.bar = tqdm(total=p.total, unit="s" if p.unit == "seconds" else "cand",
                            file=sys.stderr, dynamic_ncols=True)
        self.bar.n = p.done
        self.bar.set_postfix(evaluated=int(p.metrics.get("search/designs_evaluated", 0)),
                             pool=pool, best=_m(best), refresh=False)
        self.bar.set_description(p.message[:40], refresh=False)
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _m(auc: float | None) -> str:
    return "-" if auc is None else f"{auc:.2f} %"
