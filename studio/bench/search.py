"""What a finished (or stopped) co-design search found, from its run store.

`studio bench search --run-dir DIR` (`python benchmarks/run.py search --run-dir DIR` ->
`benchmarks/results/search.json`) reads a run folder and reports:

- its size and cost: designs evaluated, candidates by status, the run's wall time (its
  working time, `RunStore.working_time`: the wall time of its run processes, pauses between
  resumes left out) and designs per hour of it, the run's work time (the sum of its tasks'
  wall times: seeds, stones, confirmations, validations; with two workers about twice the
  wall time) and designs per hour of that, stones fine-tuned and their training steps, and
  what each stage cost (screening and racing, fine-tuning, confirming, validating);
- the seeds and the top designs by ranking score, each with M +- SE marked confirmed or
  screened, S(0), parameters, thumb and finger placements, and each top design's paired
  difference against each seed (confirmed scores: the same episodes); where the run was
  validated, each one's validated M +- SE (held-out episodes) and its validated paired
  difference against each seed, the numbers a claim of a gain stands on;
- how other presets with shipped experts (default v6, v7) would rank in the pool: their
  experts scored at the run's confirmation goals and seed (their shipped metric file when it
  is that evaluation, else a new one), paired against the best design;
- a progress plot (best ranking score and every stone's screened M against designs
  evaluated), written beside the JSON.

Nothing here runs the search; a design without a confirmed score is reported screened.
"""

from __future__ import annotations

import argparse
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from studio.errors import SearchError

__all__ = ["add_arguments", "distances_to_presets", "paired", "run", "save_plot"]

PLACEMENT = ("thumb_x", "thumb_y", "thumb_yaw", "index_x", "index_y", "index_yaw", "middle_x",
             "middle_y", "middle_yaw", "ring_x", "ring_y", "ring_yaw")
"""Parameters that place the thumb and the fingers on the palm (reported per top design)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run-dir", required=True, help="the run folder (run.sqlite)")
    parser.add_argument("--top", type=int, default=5, help="top designs reported (default 5)")
    parser.add_argument("--presets", default="v6,v7",
                        help="comma-separated presets to rank in the pool (default v6,v7; "
                             "'' for none)")
    parser.add_argument("--plot", default=None,
                        help="progress plot PNG (default: benchmarks/results/"
                             "search_progress.png beside the JSON)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from studio.search.store import RunStore

    folder = Path(args.run_dir)
    if not (folder / "run.sqlite").is_file():
        raise SearchError(f"--run-dir {str(folder)!r} holds no run.sqlite; give a search's "
                          f"run folder")
    if args.top < 1:
        raise SearchError(f"--top {args.top}: must be at least 1")
    with RunStore.open(folder) as store:
        summary = store.summary()
        designs = store.designs()
        config = summary["config"]
        top = store.top(args.top, pool_only=True)
        pool = store.top(100_000, pool_only=True)
        seeds = designs[designs.kind == "seed"]
        events = store.events()
        races = _races(designs, events)
        doc = _cost(designs, summary, races, store.working_time())
        doc["fine_tuning"] = _fine_tuning(designs, events)
        doc["racing"] = _racing(designs, races)
        doc["repair"] = _repair(store.candidates(), events)
        doc["seeds"] = [_design(r) for _, r in seeds.iterrows()]
        doc["top"] = []
        for _, r in top.iterrows():
            row = _design(r)
            row["vs_seeds"] = {str(s["name"]): paired(store, int(s["id"]), int(r["id"]))
                               for _, s in seeds.iterrows()}
            if row["validated"] is not None:
                row["validated"]["vs_seeds"] = {
                    str(s["name"]): paired(store, int(s["id"]), int(r["id"]), held_out=True)
                    for _, s in seeds.iterrows()}
            doc["top"].append(row)
        doc["presets"] = [_preset(name, store, pool, config)
                          for name in filter(None, args.presets.split(","))]
    plot = Path(args.plot) if args.plot else Path("benchmarks/results/search_progress.png")
    doc["plot"] = str(_plot(designs, plot))
    return doc


def _races(designs: pd.DataFrame, events: pd.DataFrame) -> dict[int, dict[str, Any]]:
    """Each raced stone's race record (`studio.search.race.RaceResult`) by designs.id."""
    stones = set(designs.loc[designs.kind == "stone", "id"].astype(int))
    races = {}
    for e in events[events.design_id.notna()].itertuples():
        data = e.data if isinstance(e.data, dict) else {}
        if isinstance(data.get("race"), dict) and int(e.design_id) in stones:
            races[int(e.design_id)] = data["race"]
    return races


def _cost(designs: pd.DataFrame, summary: dict[str, Any], races: dict[int, dict[str, Any]],
          elapsed: float) -> dict[str, Any]:
    stones = designs[designs.kind == "stone"]
    tuned = stones[stones.fine_tuned.astype(bool)]
    trained = stones[stones.env_steps.fillna(0) > 0]  # fine-tuning ran (kept or undone)
    # an unraced, untuned stone's time is one screen (a raced one's holds its race too)
    screened = stones[(stones.env_steps.fillna(0) == 0) & ~stones.id.isin(list(races))]
    seeds = designs[designs.kind == "seed"]
    screen = float(screened.wall_s.median()) if len(screened) else math.nan
    # A raced survivor's confirmation is its race, timed with the stone; stores written
    # before that was recorded as 0 s hold the stone's time there again: not counted twice.
    survivors = [i for i, r in races.items() if not bool(r["dropped"])]
    confirm_s = float(designs.loc[~designs.id.isin(survivors),
                                  "confirmed_wall_s"].fillna(0.0).sum())
    validate_s = float(designs.validated_wall_s.fillna(0.0).sum())
    stone_s = float(stones.wall_s.fillna(0.0).sum())
    seed_s = float(seeds.wall_s.fillna(0.0).sum())
    work = stone_s + confirm_s + seed_s + validate_s
    # a fine-tuned stone is screened twice (before and after) and trained in between
    tune_s = float((trained.wall_s - 2 * screen).clip(lower=0.0).sum()) if len(trained) else 0.0
    evaluated = int(designs.auc.notna().sum())
    from studio.search.config import config_from_json

    # the config the run ran with: its stored keys, and the defaults a resume reads for any
    # key stored before it existed (`validate_top` of an older run)
    config = config_from_json(summary["config"], "the run's config").to_json()
    return {
        "run_dir": summary["run_dir"], "status": summary["status"],
        "metric_version": summary["metric_version"],
        "algorithm": config.get("algorithm", "ga"),
        "config": {k: config.get(k) for k in ("N", "algorithm", "xi", "q", "q_frac", "theta_M",
                                              "repair", "race", "race_z", "tune_margin",
                                              "stone_budget", "eval_goals", "max_failed",
                                              "confirm_top", "confirm_goals",
                                              "validate_top", "seed",
                                              "workers")},
        "candidates": summary["candidates"],
        "designs": evaluated, "stones": len(stones), "pool_size": summary["pool_size"],
        "designs_confirmed": summary["designs_confirmed"],
        "designs_validated": summary["designs_validated"],
        "validation_seeds": sorted(int(v) for v in designs.validated_seed.dropna().unique()),
        "wall_s": round(elapsed, 1),
        "designs_per_hour": round(3600.0 * evaluated / elapsed, 1) if elapsed > 0 else None,
        "work_s": round(work, 1),
        "designs_per_work_hour": round(3600.0 * evaluated / work, 1) if work > 0 else None,
        "stones_fine_tuned": len(tuned),
        "stones_trained": len(trained),
        "fine_tuned_fraction": round(len(tuned) / len(stones), 3) if len(stones) else None,
        "fine_tune_steps": int(stones.env_steps.fillna(0).sum()),
        "fine_tuned_passed": int((trained.status == "passed").sum()),
        "stage_s": {"seeds": round(seed_s, 1),
                    "screening_and_racing": round(stone_s - tune_s, 1),
                    "fine_tuning": round(tune_s, 1),
                    "confirming": round(confirm_s, 1),
                    "validating": round(validate_s, 1),
                    "screen_median": None if math.isnan(screen) else round(screen, 1)},
    }


def _racing(designs: pd.DataFrame, races: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """What racing spent: stones raced, dropped and kept, and the goals (and nominal
    episodes: goals x 18 instances x the force levels) and median seconds each kind was
    scored in. A dropped stone was scored on at least its first batch, so it counts as an
    evaluated design."""
    from studio.task.definition import FORCE_LEVELS

    wall = designs.set_index("id").wall_s
    per_goal = 18 * FORCE_LEVELS
    out: dict[str, Any] = {"stones_raced": len(races), "episodes_per_goal": per_goal}
    for kind, keep in (("dropped", True), ("kept", False)):
        ids = [i for i, r in races.items() if bool(r["dropped"]) == keep]
        goals = [int(races[i]["goals"]) for i in ids]
        out[kind] = len(goals)
        out[f"goals_per_{kind}"] = round(float(np.mean(goals)), 2) if goals else None
        out[f"episodes_per_{kind}"] = round(float(np.mean(goals)) * per_goal) if goals else None
        out[f"seconds_per_{kind}"] = (round(float(wall.loc[ids].median()), 1)
                                      if ids else None)
    out["goals_total"] = int(sum(int(r["goals"]) for r in races.values()))
    return out


def _repair(candidates: pd.DataFrame, events: pd.DataFrame) -> dict[str, Any]:
    """How the GA's children fared: the fraction feasible as proposed, repaired (by
    method) and feasible after repair, from each candidate's recorded repair."""
    keyed = {str(e.key): e.data for e in events.itertuples() if isinstance(e.data, dict)}
    found = [keyed.get(f"candidate:{int(c)}", {}).get("repair") for c in candidates.id]
    recs: list[dict[str, Any]] = [r for r in found if isinstance(r, dict)]
    if not recs:
        return {"children": 0}
    methods = [str(r["method"]) for r in recs]
    n = len(recs)
    return {"children": n,
            "feasible_as_proposed": round(sum(r["checks"] == 1 and r["feasible"]
                                              for r in recs) / n, 3),
            "repaired": {m: methods.count(m) for m in ("spread", "segment")},
            "feasible_after_repair": round(sum(bool(r["feasible"]) for r in recs) / n, 3),
            "repair_distance_mean": round(float(np.mean([r["distance"] for r in recs
                                                         if r["method"] != "none"] or [0.0])),
                                          4)}


def _fine_tuning(designs: pd.DataFrame, events: pd.DataFrame) -> dict[str, Any]:
    """What fine-tuning bought: each stone's M before (the inherited policy, from its
    event's data) and after, for the stones that were fine-tuned."""
    from studio.task.auc import mean_se

    stones = designs[designs.kind == "stone"].set_index("id")
    before: dict[int, float] = {}
    after: dict[int, float] = {}
    for e in events[events.design_id.notna()].itertuples():
        data = e.data if isinstance(e.data, dict) else {}
        if data.get("zero_shot_auc") is not None:
            before[int(e.design_id)] = float(data["zero_shot_auc"])
        if data.get("tuned_auc") is not None:
            after[int(e.design_id)] = float(data["tuned_auc"])
    trained = stones[stones.env_steps.fillna(0) > 0]
    known = [i for i in trained.index if i in before]
    # the fine-tuned policy's M less the inherited one's, on the same episodes (before the
    # tuned_auc field, a stone's M after fine-tuning was its recorded M)
    gains = np.array([after.get(i, float(trained.loc[i, "auc"])) - before[i] for i in known])
    below = [i for i in stones.index if i in before and stones.loc[i, "env_steps"] == 0
             and stones.loc[i, "status"] == "failed"]
    out: dict[str, Any] = {
        "stones_trained": len(trained), "kept_fine_tuned": int(trained.fine_tuned.sum()),
        "with_zero_shot_m": len(known), "failed_without_fine_tuning": len(below),
        "passed_after": int((trained.status == "passed").sum())}
    if len(gains):
        m, se = mean_se(gains)
        out.update({"gain_mean": round(m, 3), "gain_se": None if math.isnan(se) else round(se, 3),
                    "gains": [round(g, 2) for g in gains.tolist()]})
    return out


def _design(r: pd.Series) -> dict[str, Any]:
    confirmed = bool(r["confirmed"])
    auc = r["confirmed_auc"] if confirmed else r["auc"]
    se = r["confirmed_auc_se"] if confirmed else r["auc_se"]
    s0 = r["confirmed_success_at_zero"] if confirmed else r["success_at_zero"]
    params = r["parameters"]
    return {"id": int(r["id"]), "name": str(r["name"]), "kind": str(r["kind"]),
            "score": "confirmed" if confirmed else "screened",
            "auc": _num(auc), "auc_se": _num(se), "success_at_zero": _num(s0),
            "screened_auc": _num(r["auc"]),
            "goals": int(r["confirmed_goals"]) if confirmed else None,
            "fine_tuned": bool(r["fine_tuned"]) if r["kind"] == "stone" else None,
            "lineage": list(r["lineage"] or []),
            "validated": ({"auc": _num(r["validated_auc"]), "auc_se": _num(r["validated_auc_se"]),
                           "success_at_zero": _num(r["validated_success_at_zero"]),
                           "goals": int(r["validated_goals"]), "seed": int(r["validated_seed"])}
                          if bool(r.get("validated", False)) else None),
            "placement": {k: params.get(k) for k in PLACEMENT if k in params},
            "distance_to_presets": distances_to_presets(r["vector"]),
            "parameters": params}


def distances_to_presets(vector: Any) -> dict[str, float]:
    """Normalized L2 distance of a design vector to each preset (docs/design-space.md)."""
    from studio.design import PRESETS

    x = np.asarray(vector, dtype=float)
    return {name: round(float(np.linalg.norm(x - d.normalized())), 4)
            for name, d in PRESETS.items()}


def paired(store: Any, a: int, b: int, held_out: bool = False) -> dict[str, Any] | None:
    """The paired difference M(b) - M(a) of two confirmed (or validated) designs with its
    SE in SE units; None when one of them has no such score."""
    from studio.search.confirm import paired_difference

    try:
        p = paired_difference(store, a, b, held_out=held_out)
    except SearchError:
        return None  # one of them is not confirmed/validated (or on other episodes)
    return {"diff": p["diff"], "diff_se": p["diff_se"],
            "in_se": round(p["diff"] / p["diff_se"], 2) if p["diff_se"] else None}


def _preset(name: str, store: Any, pool: pd.DataFrame, config: dict[str, Any]
            ) -> dict[str, Any]:
    """Preset `name`'s expert scored on the run's confirmation episodes, ranked in `pool`."""
    from studio.design import resolve_design
    from studio.policies.checkpoint import load_policy
    from studio.policies.experts import POLICY_DIR
    from studio.policies.place import task_for
    from studio.task.auc import mean_se
    from studio.task.metric import evaluate

    goals, seed = int(config["confirm_goals"]), int(config["seed"])
    version = store.meta("metric_version")
    path = POLICY_DIR / f"{name}.metric.json"
    shipped = json.loads(path.read_text()) if path.is_file() else {}
    import mujoco

    # Reused only when measured on these episodes and this physics (a MuJoCo release can
    # move a score: docs/task-and-metric.md#physics-version).
    if (shipped.get("goals"), shipped.get("seed"), shipped.get("metric_version"),
            shipped.get("level", "grasp"), shipped.get("mujoco")) == (
                goals, seed, version, "grasp", mujoco.__version__):
        per_goal, source = np.asarray(shipped["per_goal"], dtype=float), str(path.name)
    else:
        policy = POLICY_DIR / f"{name}.pt"
        if not policy.is_file():
            raise SearchError(f"preset {name!r} has no shipped expert to rank")
        task = task_for(resolve_design(name))
        ev = evaluate(task, load_policy(policy, task), goals=goals, seed=seed)
        per_goal, source = np.asarray(ev.per_goal, dtype=float), "evaluated"
    auc, se = mean_se(per_goal)
    confirmed = pool[pool.confirmed.astype(bool)]
    rank = 1 + int((confirmed.confirmed_auc > auc).sum())
    out: dict[str, Any] = {"name": name, "auc": round(auc, 3), "auc_se": round(se, 3),
                           "scores_from": source, "rank_among_confirmed": rank,
                           "confirmed_in_pool": len(confirmed)}
    if len(confirmed):
        best = confirmed.sort_values("confirmed_auc", ascending=False).iloc[0]
        d = per_goal - np.asarray(best["confirmed_per_goal"], dtype=float)
        diff, dse = mean_se(d)
        out["vs_best"] = {"best": str(best["name"]), "diff": round(diff, 3),
                          "diff_se": round(dse, 3)}
    return out


def _plot(designs: pd.DataFrame, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    d = designs[designs.auc.notna()].sort_values("id").reset_index(drop=True)
    n = np.arange(1, len(d) + 1)
    score = d.confirmed_auc.where(d.confirmed.astype(bool), d.auc)
    pooled = d.in_pool.astype(bool)
    best = pd.Series(np.where(pooled, score, -np.inf)).cummax()
    fig, ax = plt.subplots(figsize=(7.5, 4.2), dpi=110)
    tuned = d.fine_tuned.fillna(False).astype(bool)
    ax.scatter(n[pooled & ~tuned], d.auc[pooled & ~tuned], s=12, c="tab:blue",
               label="screened M, pooled")
    ax.scatter(n[pooled & tuned], d.auc[pooled & tuned], s=18, c="tab:green", marker="^",
               label="screened M, pooled after fine-tuning")
    ax.scatter(n[~pooled], d.auc[~pooled], s=12, c="tab:gray", marker="x",
               label="screened M, not pooled")
    conf = d.confirmed.astype(bool)
    ax.errorbar(n[conf], d.confirmed_auc[conf], yerr=d.confirmed_auc_se[conf], fmt="o",
                mfc="none", c="tab:red", ms=6, label="confirmed M +- SE")
    ax.step(n, best, where="post", c="k", lw=1.2, label="best ranking score in the pool")
    ax.set_xlabel("designs evaluated (seeds and stones, in order)")
    ax.set_ylabel("M [%] (AUC of success against force)")
    return save_plot(fig, ax, path)


def save_plot(fig: Any, ax: Any, path: Path) -> Path:
    """Finish a one-axes progress plot (legend, grid) and write it as PNG, atomically."""
    import matplotlib.pyplot as plt

    from studio.atomic import write_bytes_atomic

    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return write_bytes_atomic(path, buf.getvalue())


def _num(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return None if math.isnan(f) else round(f, 3)
