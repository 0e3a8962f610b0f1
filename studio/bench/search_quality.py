"""How well the search searches: each proposer (`ga`, `bo`) at the same wall budget, from the
same seeds, a few seeds each (`studio bench search-quality`).

Each (algorithm, seed) is a real search run (`studio search`, the `standard` budget by default
with `algorithm`, `seed` and `wall_s` set) in its own folder under `--out-dir`: sampling stops
at the wall budget, then the run ends its chains, confirms its top K and validates its best
and its seeds on held-out episodes, as any run does. A folder that holds a stopped run is
resumed and a finished one is read as it is, so the benchmark can span sessions;
`--report-only` starts and resumes nothing, reports the finished runs and lists the others
under `pending`.

Per run it reports:
- designs evaluated (seeds and stones; a stone dropped by its race counts, it was scored on
  at least one goal batch), the run's wall time (its working time,
  `RunStore.working_time`: pauses between resumes left out), designs per hour;
- goals and nominal episodes per evaluated design (goals x 18 instances x the force levels,
  from the stored goal counts: screens, races, confirmations and validations);
- the best design by confirmed M and its paired difference to v5 on the held-out episodes
  (validated scores: the numbers a gain stands on), and to v5 on the run's episodes;
- the curve: after each confirmed pool design, by wall time, the best confirmed paired
  difference to v5 so far; its last point within the wall budget (the same budget for
  every run), and at the shortest run's end (`common_time_s`): the tail after the budget
  (running chains finish, the top K is confirmed and validated) differs between runs, and a
  run whose long chain finishes in its tail would otherwise be compared over more time;
  the tail's length (`tail_s`);
- each top design's distance from the presets;
- how far apart the candidates are (`candidate_spacing`): each candidate's distance to the
  nearest earlier one, its minimum and the count under `TWIN_DISTANCE` (a proposal made
  beside one still running wastes a worker on the same hand).
A plot of the curves (held-out end points marked) is written beside the JSON.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from studio.errors import SearchError

__all__ = ["add_arguments", "candidate_spacing", "measure_run", "run"]

DEFAULT_PLOT = "benchmarks/results/search_quality.png"
TWIN_DISTANCE = 0.06
"""Normalized L2 under which two candidates count as twins (`candidate_spacing`); measured
spacings: docs/results/2026-12-24-search-quality.md."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--wall-min", type=float, default=45.0,
                        help="wall budget of each run's sampling [min] (default 45)")
    parser.add_argument("--algorithms", default="ga,bo", help="comma-separated (default ga,bo)")
    parser.add_argument("--seeds", default="0,1", help="comma-separated search seeds "
                                                       "(default 0,1)")
    parser.add_argument("--budget", default="standard",
                        help="search budget the runs start from (default standard)")
    parser.add_argument("--out-dir", default="out/search-quality",
                        help="folder of the runs, one per algorithm and seed (default "
                             "out/search-quality); existing runs are resumed or read")
    parser.add_argument("--plot", default=None, help=f"plot PNG (default {DEFAULT_PLOT})")
    parser.add_argument("--report-only", action="store_true",
                        help="start and resume nothing: report the finished runs, list the "
                             "others as pending")


def run(args: argparse.Namespace, worker_fn: Any = None,
        changes: dict[str, Any] | None = None) -> dict[str, Any]:
    """The benchmark (module docstring); `worker_fn` and config `changes` are for tests (a
    stand-in simulation, a small pool)."""
    algorithms, seeds = _checked(args)
    out = Path(args.out_dir)
    report_only = bool(getattr(args, "report_only", False))
    runs, pending = [], []
    for a in algorithms:
        for s in seeds:
            folder = out / f"{a}-s{s}"
            status = _status(folder)
            if report_only and status != "finished":
                pending.append({"run_dir": str(folder), "algorithm": a, "seed": s,
                                "status": status})
                continue
            runs.append(_one(folder, status, a, s, args, worker_fn, changes or {}))
    if not runs:
        raise SearchError(f"no finished run in {str(out)!r} to report (--report-only); run "
                          f"`studio bench search-quality` without it to start them")
    # the runs' tails differ (a long chain running at the budget goes on): compare them at
    # the budget, and at the shortest run's end, as well as at their own ends
    common = min(r["wall_s"] for r in runs)
    for r in runs:
        r["best_confirmed_at_common"] = best_at(r["curve"], common)
    doc: dict[str, Any] = {"wall_budget_s": round(60.0 * args.wall_min, 1),
                           "budget": args.budget, "common_time_s": common, "runs": runs,
                           "pending": pending,
                           "by_algorithm": {a: _mean(r for r in runs if r["algorithm"] == a)
                                            for a in algorithms}}
    doc["plot"] = str(_plot(runs, Path(args.plot or DEFAULT_PLOT), 60.0 * args.wall_min))
    return doc


def _checked(args: argparse.Namespace) -> tuple[list[str], list[int]]:
    """The algorithms and seeds `args` name; a StudioError names a bad option."""
    from studio.search.config import ALGORITHMS, SEARCH_BUDGETS

    algorithms = [a for a in args.algorithms.split(",") if a]
    bad = [a for a in algorithms if a not in ALGORITHMS]
    if bad or not algorithms:
        raise SearchError(f"--algorithms {args.algorithms!r}; allowed: "
                          f"{', '.join(ALGORITHMS)}, comma-separated")
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s]
    except ValueError:
        seeds = []
    if not seeds or min(seeds) < 0:
        raise SearchError(f"--seeds {args.seeds!r}; expected integers >= 0, comma-separated")
    if not (math.isfinite(args.wall_min) and args.wall_min > 0):
        raise SearchError(f"--wall-min {args.wall_min}; must be minutes > 0")
    if args.budget not in SEARCH_BUDGETS:
        raise SearchError(f"--budget {args.budget!r}; allowed: {', '.join(SEARCH_BUDGETS)}")
    return algorithms, seeds


def _status(folder: Path) -> str:
    """A run folder's status: `missing` (not started), else its store's."""
    from studio.search.store import RunStore

    if not (folder / "run.sqlite").is_file():
        return "missing"
    with RunStore.open(folder, readonly=True) as store:
        return str(store.summary()["status"])


def best_at(curve: list[dict[str, Any]], t_s: float) -> dict[str, Any] | None:
    """The last point of a run's curve (`measure_run`) at or before `t_s` [s]: the best
    confirmed design by then; None before the first."""
    points = [p for p in curve if p["t_s"] <= t_s]
    return points[-1] if points else None


def _one(folder: Path, status: str, algorithm: str, seed: int, args: argparse.Namespace,
         worker_fn: Any, changes: dict[str, Any]) -> dict[str, Any]:
    from studio.progress import terminal_bar
    from studio.search.config import SearchConfig
    from studio.search.runner import run_foreground
    from studio.search.store import RunStore

    kw = {} if worker_fn is None else {"worker_fn": worker_fn}
    config, resume = None, False
    if status != "missing":
        resume = status != "finished"
    else:
        config = SearchConfig.for_budget(args.budget, **{
            "algorithm": algorithm, "seed": seed, "wall_s": 60.0 * args.wall_min, "N": 100_000,
            **changes})
    if config is not None or resume:
        # SIGTERM / SIGINT stop the run at a stone boundary (resumable), and the benchmark
        # with it; progress counts the run's working time against its wall budget
        with terminal_bar(f"{algorithm} seed {seed}", "s", messages=True,
                          tty_only=False) as bar:
            summary = run_foreground(folder, config, resume=resume, progress_fn=bar, **kw)
        if summary["status"] != "finished":
            raise SearchError(f"run {str(folder)!r} {summary['status']}; run `studio bench "
                              f"search-quality` with the same --out-dir again to resume it")
    with RunStore.open(folder, readonly=True) as store:
        return measure_run(store)


def measure_run(store: Any) -> dict[str, Any]:
    """One run's figures (module docstring) from its store."""
    from studio.bench.search import distances_to_presets, paired
    from studio.task.definition import FORCE_LEVELS

    summary = store.summary()
    designs = store.designs()
    config = summary["config"]
    wall = store.working_time()  # pauses between resumes left out
    scored = designs[designs.auc.notna()]
    goals = _goals(store, scored)
    seeds = designs[designs.kind == "seed"].set_index("name")
    if "v5" not in seeds.index:
        raise SearchError(f"run {summary['run_dir']!r} has no v5 seed to compare with")
    v5 = int(seeds.loc["v5", "id"])
    curve = []
    best_so_far = -math.inf
    pool = designs[designs.in_pool.astype(bool) & designs.confirmed.astype(bool)]
    for _, r in pool.sort_values("confirmed_at").iterrows():
        p = None if int(r["id"]) == v5 else paired(store, v5, int(r["id"]))
        if p is None:  # v5 itself, or v5 not confirmed (a run whose top K left it out)
            continue
        if p["diff"] > best_so_far:
            best_so_far = p["diff"]
            curve.append({"t_s": round(store.working_time(float(r["confirmed_at"])), 1),
                          "design": str(r["name"]),
                          "diff": p["diff"], "diff_se": p["diff_se"]})
    top = store.top(5, pool_only=True)
    best = None
    non_seed = top[top.kind != "seed"]
    if len(non_seed):
        r = non_seed.iloc[0]
        best = {"id": int(r["id"]), "name": str(r["name"]),
                "confirmed": paired(store, v5, int(r["id"])),
                "held_out": paired(store, v5, int(r["id"]), held_out=True),
                "distance_to_presets": distances_to_presets(r["vector"])}
    # the tail after the budget (chains that were running end, the top K is confirmed and
    # validated) is not the same length for every run: the best confirmed by the budget too
    budget = config.get("wall_s")
    per_goal = 18 * FORCE_LEVELS
    return {"run_dir": summary["run_dir"], "algorithm": config.get("algorithm", "ga"),
            "seed": int(config["seed"]), "status": summary["status"],
            "metric_version": summary["metric_version"], "wall_s": round(wall, 1),
            "designs": len(scored), "candidates": summary["candidates"],
            "designs_per_hour": round(3600.0 * len(scored) / wall, 1) if wall > 0 else None,
            "goals_per_design": round(goals / len(scored), 2) if len(scored) else None,
            "episodes_per_design": round(per_goal * goals / len(scored)) if len(scored) else None,
            "best": best, "curve": curve,
            "best_confirmed_in_budget": best_at(curve, math.inf if budget is None
                                                else float(budget)),
            "tail_s": None if budget is None else round(max(0.0, wall - float(budget)), 1),
            "candidate_spacing": candidate_spacing(store.candidates()),
            "top": [{"name": str(r["name"]), "auc": round(float(r["score"]), 3),
                     "distance_to_presets": distances_to_presets(r["vector"])}
                    for _, r in top.iterrows()]}


def candidate_spacing(cands: pd.DataFrame) -> dict[str, Any]:
    """Each candidate's normalized distance to the nearest earlier candidate (by id): the
    smallest and how many are under `TWIN_DISTANCE`; None with fewer than two."""
    rows = cands.sort_values("id")
    vectors = np.vstack(rows.vector.to_list()) if len(rows) else np.zeros((0, 0))  # (C, D)
    nearest = [float(np.min(np.linalg.norm(vectors[:k] - vectors[k], axis=1)))
               for k in range(1, len(vectors))]
    return {"min": round(min(nearest), 4) if nearest else None,
            "twins": sum(d < TWIN_DISTANCE for d in nearest), "of": len(nearest),
            "twin_distance": TWIN_DISTANCE}


def _goals(store: Any, scored: pd.DataFrame) -> int:
    """Goals the run scored its designs on: each design's screen or race (its event's
    `goals`, else the config's eval_goals), plus confirmations not run by a race, plus
    validations."""
    eval_goals = int(store.summary()["config"].get("eval_goals", 4))
    events = store.events()
    raced: dict[int, int] = {}
    for e in events[events.design_id.notna()].itertuples():
        data = e.data if isinstance(e.data, dict) else {}
        if data.get("goals") and data.get("race") is not None:
            raced[int(e.design_id)] = int(data["goals"])
    total = 0
    for _, r in scored.iterrows():
        rid = int(r["id"])
        total += raced.get(rid, eval_goals)
        if bool(r["confirmed"]) and rid not in raced:
            total += int(r["confirmed_goals"])
        if bool(r.get("validated", False)):
            total += int(r["validated_goals"])
    return total


def _mean(runs: Any) -> dict[str, Any]:
    """Means over an algorithm's runs; a run without the figure is counted, not averaged
    (`*_missing`)."""
    rows = list(runs)
    held = [r["best"]["held_out"]["diff"] for r in rows
            if r["best"] and r["best"]["held_out"] is not None]
    rate = [r["designs_per_hour"] for r in rows if r["designs_per_hour"] is not None]

    def diffs(key: str) -> list[float]:
        return [r[key]["diff"] for r in rows if r.get(key)]

    in_budget, common = diffs("best_confirmed_in_budget"), diffs("best_confirmed_at_common")
    return {"runs": len(rows),
            "designs_per_hour": round(float(np.mean(rate)), 1) if rate else None,
            "best_held_out_diff_mean": round(float(np.mean(held)), 3) if held else None,
            "best_held_out_diffs": held,
            "best_held_out_missing": len(rows) - len(held),
            "best_confirmed_in_budget_diffs": in_budget,
            "best_confirmed_at_common_diffs": common}


def _plot(runs: list[dict[str, Any]], path: Path, budget_s: float) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from studio.bench.search import save_plot

    fig, ax = plt.subplots(figsize=(7.5, 4.2), dpi=110)
    colors = {"ga": "tab:blue", "bo": "tab:orange"}
    for r in runs:
        c = colors.get(r["algorithm"], "k")
        label = f"{r['algorithm']} seed {r['seed']}"
        if r["curve"]:
            t = [p["t_s"] / 60 for p in r["curve"]] + [r["wall_s"] / 60]
            d = [p["diff"] for p in r["curve"]] + [r["curve"][-1]["diff"]]
            ax.step(t, d, where="post", c=c, lw=1.2,
                    ls="-" if r["seed"] % 2 == 0 else "--", label=label + " (confirmed)")
        held = (r["best"] or {}).get("held_out")
        if held is not None:
            ax.errorbar([r["wall_s"] / 60], [held["diff"]], yerr=[2 * (held["diff_se"] or 0)],
                        fmt="D", c=c, ms=6, mfc="none", capsize=3)
    ax.axhline(0.0, c="gray", lw=0.8)
    ax.axvline(budget_s / 60, c="k", lw=0.8, ls=":")
    ax.annotate("wall budget: sampling stops,\nrunning chains finish", (budget_s / 60, 0.97),
                xycoords=("data", "axes fraction"), xytext=(-4, 0), textcoords="offset points",
                fontsize=7, va="top", ha="right")
    ax.set_xlabel("wall time [min]")
    ax.set_ylabel("best design's M - v5's M [points], paired")
    ax.set_title("best confirmed design against v5 (steps); held-out at the end (diamonds, "
                 "+-2 SE)", fontsize=8)
    return save_plot(fig, ax, path)
