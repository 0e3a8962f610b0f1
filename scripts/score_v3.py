"""Score the presets' scripted grasps under benchmark v3 and write
`benchmarks/results/metric_v3.json`.

    .venv/bin/python scripts/score_v3.py [--goals 32] [--seeds 0,1,2,3,4] [--flat-seeds 0,1]
                                         [--out FILE]
    .venv/bin/python scripts/score_v3.py --tables    # the Markdown tables of the JSON

For each of v3, v5, v6, v7, as fabricated (their own fingertips) at every seed of
`--seeds` and with flat tips at every seed of `--flat-seeds`: M +- SE, S(0), M - 100 S(0),
M per instance and per object, the instances at AUC >= 95 % and the wall time (with the
machine's load average beside it: the scores do not depend on the load, the wall time
does). Then: every paired difference between presets with its SE, per seed and pooled over
the seeds (the per-goal differences of all seeds together: each seed's goals are new
episodes); each preset as fabricated against flat tips, paired (on the flat seeds); the
thumb ablation of each preset (first seed); and the paper-literal range, 0-1 N over 11
levels (first seed). About 30 minutes on 2 idle cores with the defaults. `--tables` prints
the tables of docs/task-and-metric.md from the JSON (a test checks the page against it).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from studio.atomic import write_bytes_atomic
from studio.design import PRESETS, HandDesign
from studio.policies.place import task_for
from studio.progress import terminal_bar
from studio.task.auc import mean_se
from studio.task.definition import TaskConfig
from studio.task.metric import DEFAULT_GOALS, Evaluation, evaluate, paired_difference

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "metric_v3.json"
NAMES = ("v3", "v5", "v6", "v7")


def _score(design: HandDesign, config: TaskConfig, goals: int, seed: int) -> Evaluation:
    from studio.policies.builtin import ScriptedPolicy

    task = task_for(design, config)
    label = f"{design.name} {design.fingertip} seed {seed} {config.metric_version[:8]}"
    with terminal_bar(label, "episodes", tty_only=False) as progress:
        return evaluate(task, ScriptedPolicy(task), goals=goals, seed=seed,
                        progress_fn=progress)


def _row(ev: Evaluation) -> dict[str, Any]:
    ceiling = sorted(k for k, v in ev.per_instance.items() if v >= 95.0)
    return {"auc": round(ev.auc, 3), "auc_se": round(ev.auc_se, 3),
            "success_at_zero": round(ev.success_at_zero, 4),
            "auc_minus_100_s0": round(ev.auc - 100.0 * ev.success_at_zero, 2),
            "instances_at_95": ceiling,
            "per_object": {k: round(v, 2) for k, v in ev.per_object.items()},
            "per_instance": {k: round(v, 2) for k, v in ev.per_instance.items()},
            "curve": [round(float(s), 4) for s in ev.curve["success"]],
            "simulated": ev.simulated, "episodes": ev.episodes, "diverged": ev.diverged,
            "wall_s": round(ev.wall_s, 1), "load_1min": round(os.getloadavg()[0], 2)}


def _pooled(pairs: list[tuple[Evaluation, Evaluation]]) -> dict[str, Any]:
    """M(B) - M(A) over the per-goal differences of every seed together."""
    d = np.concatenate([np.asarray(b.per_goal) - np.asarray(a.per_goal) for a, b in pairs])
    m, se = mean_se(d)
    return {"diff": round(m, 3), "diff_se": round(se, 3), "goals": int(d.size),
            "in_se": round(m / se, 2) if se > 0 else None}


def _pm(row: dict[str, Any]) -> str:
    return f"{row['auc']:.1f} ± {row['auc_se']:.1f}"


def _diff(d: dict[str, Any]) -> str:
    sd = f" ({d['in_se']:+.1f} SE)" if d["in_se"] is not None else ""
    return f"{d['diff']:+.2f} ± {d['diff_se']:.2f}{sd}"


def tables(doc: dict[str, Any]) -> str:
    """The Markdown tables of docs/task-and-metric.md for a metric_v3.json document."""
    first, seeds = str(doc["seeds"][0]), doc["seeds"]
    objects = list(next(iter(doc["presets"].values()))[first]["per_object"])
    lines = [f"Scripted grasp, {doc['goals']} goals, seed {first} unless noted, "
             f"`{doc['metric_version']}`, MuJoCo {doc['mujoco']}. M ± SE [%]; per-object "
             "columns are M [%]; \"at 95\" counts the instances with M >= 95 %.", "",
             "| design (tip) | M ± SE | M, seeds " + ", ".join(map(str, seeds))
             + " | S(0) | M - 100 S(0) | at 95 | " + " | ".join(objects) + " |",
             "|---" * (6 + len(objects)) + "|"]
    for name, rows in doc["presets"].items():
        r = rows[first]
        ms = [rows[str(k)]["auc"] for k in seeds]
        lines.append(f"| {name} ({PRESETS[name].fingertip}) | {_pm(r)} | "
                     + ", ".join(f"{m:.1f}" for m in ms)
                     + f" | {r['success_at_zero']:.3f} | {r['auc_minus_100_s0']:+.1f} | "
                     f"{len(r['instances_at_95'])} | "
                     + " | ".join(f"{r['per_object'][o]:.1f}" for o in objects) + " |")
    lines += ["", "| design | flat tips, M ± SE | flat - fabricated (paired) | no thumb "
              "(change) | 0-1 N over 11 levels: M, S(0) | wall [s] (load) |",
              "|---|---|---|---|---|---|"]
    for name in doc["presets"]:
        r, flat = doc["presets"][name][first], doc["flat_tips"][name][first]
        tip = doc["tips_paired"][name]["flat_minus_fabricated"]
        no_thumb, paper = doc["ablate_thumb"][name], doc["paper_range"][name]
        same = PRESETS[name].fingertip == "flat"
        lines.append(
            f"| {name} | {_pm(flat)} | "
            + ("0 (already flat)" if same else
               f"{tip['diff']:+.1f} ± {tip['diff_se']:.1f} ({tip['goals']} goals)")
            + f" | {no_thumb['auc']:.1f} ({no_thumb['minus_full']:+.1f}) | "
            f"{paper['auc']:.1f}, {paper['success_at_zero']:.3f} | "
            f"{r['wall_s']:.0f} ({r['load_1min']:.1f}) |")
    lines += ["", "Paired differences M(B) - M(A) [points], the per-goal differences of seeds "
              + ", ".join(map(str, seeds)) + " pooled (as fabricated) and of seeds "
              + ", ".join(map(str, doc["flat_seeds"])) + " (flat tips):", "",
              "| B - A | as fabricated | flat tips |", "|---|---|---|"]
    for key, row in doc["paired"]["fabricated"].items():
        a, b = row["pooled"], doc["paired"]["flat"][key]["pooled"]
        lines.append(f"| {key} | {_diff(a)} | {_diff(b)} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=DEFAULT_GOALS)
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--flat-seeds", default="0,1")
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--tables", action="store_true",
                        help="print the Markdown tables of --out and exit")
    args = parser.parse_args(argv)
    if args.tables:
        print(tables(json.loads(args.out.read_text(encoding="utf-8"))), end="")
        return 0
    seeds = [int(s) for s in args.seeds.split(",")]
    flat_seeds = [int(s) for s in args.flat_seeds.split(",")]
    t0 = time.perf_counter()
    config = TaskConfig()
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True, check=False).stdout.strip()
    doc: dict[str, Any] = {
        "command": "python scripts/score_v3.py " + " ".join(argv or sys.argv[1:]),
        "commit": commit, "mujoco": mujoco.__version__, "cores": os.cpu_count(),
        "metric_version": config.metric_version, "policy": "scripted", "goals": args.goals,
        "seeds": seeds, "flat_seeds": flat_seeds, "forces": [round(f, 4) for f in
                                   np.linspace(0.0, config.force_max, config.force_levels)],
        "presets": {}, "flat_tips": {}, "paired": {}, "tips_paired": {}, "ablate_thumb": {},
        "paper_range": {}}
    evs: dict[tuple[str, str, int], Evaluation] = {}
    for variant in ("fabricated", "flat"):
        for name in NAMES:
            design = PRESETS[name] if variant == "fabricated" else replace(
                PRESETS[name], fingertip="flat")
            rows = {}
            for seed in (seeds if variant == "fabricated" else flat_seeds):
                evs[(name, variant, seed)] = ev = _score(design, config, args.goals, seed)
                rows[str(seed)] = _row(ev)
                print(f"{name} {variant} seed {seed}: M = {ev.auc:.2f} +- {ev.auc_se:.2f}, "
                      f"S(0) {ev.success_at_zero:.3f}, {ev.wall_s:.0f} s", flush=True)
            doc["presets" if variant == "fabricated" else "flat_tips"][name] = rows
    for name in NAMES:
        doc["tips_paired"][name] = {
            "flat_minus_fabricated": _pooled([(evs[(name, "fabricated", s)],
                                               evs[(name, "flat", s)]) for s in flat_seeds]),
            "fingertip": PRESETS[name].fingertip}
    for variant, vseeds in (("fabricated", seeds), ("flat", flat_seeds)):
        table = {}
        for i, a in enumerate(NAMES):
            for b in NAMES[i + 1:]:
                per_seed = {str(s): paired_difference(evs[(a, variant, s)], evs[(b, variant, s)])
                            for s in vseeds}
                table[f"{b}-{a}"] = {"pooled": _pooled([(evs[(a, variant, s)],
                                                         evs[(b, variant, s)]) for s in vseeds]),
                                     "per_seed": {k: {"diff": v["diff"], "diff_se": v["diff_se"]}
                                                  for k, v in per_seed.items()}}
        doc["paired"][variant] = table
    for name in NAMES:
        ablated = _score(PRESETS[name], replace(config, ablate=("thumb",)), args.goals, seeds[0])
        base = evs[(name, "fabricated", seeds[0])]
        doc["ablate_thumb"][name] = {**_row(ablated),
                                     "minus_full": round(ablated.auc - base.auc, 2)}
        paper = _score(PRESETS[name], replace(config, force_max=1.0, force_levels=11),
                       args.goals, seeds[0])
        doc["paper_range"][name] = _row(paper)
        doc["paper_range"][name]["metric_version"] = paper.metric_version
        print(f"{name}: no thumb {ablated.auc:.2f}, 0-1 N {paper.auc:.2f}", flush=True)
    doc["wall_s"] = round(time.perf_counter() - t0, 1)
    write_bytes_atomic(args.out, (json.dumps(doc, indent=1) + "\n").encode())
    print(f"wrote {args.out} in {doc['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
