"""Score the presets at the paper's goal poses: level `poses` (per pose) and level `place`.

For each preset (v3, v5, v6, v7) and policy (the scripted baseline; a policy file per
preset with `--policy v5=PATH`), runs `studio.task.metric.evaluate` at level poses (the four
poses in turn, so `--goals` should be a multiple of 4) and at level place, all at seed 0 so
every design sees the same episodes, and writes `benchmarks/results/poses_v2.json`: M +- SE,
S(0) and the per-pose table per preset, paired differences against v5, and the paper's
real-world per-pose averages (its Table "pose_results") beside them.
Run: `python scripts/pose_table.py [--goals 16] [--place-goals 16] [--policy v5=PATH]`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "poses_v2.json"
PRESETS = ("v3", "v5", "v6", "v7")
PAPER = {  # Table "pose_results", average scores of the teleoperated hands [0..1]
    "horizontal": {"v3": 0.86, "v5": 0.94, "v6": 0.98, "v7": 0.97},
    "tilt45": {"v3": 0.80, "v5": 0.92, "v6": 0.91, "v7": 0.88},
    "cigarette": {"v3": 0.85, "v5": 0.80, "v6": 0.89, "v7": 0.94},
    "vertical": {"v3": 0.80, "v5": 0.79, "v6": 0.91, "v7": 0.93},
    "table-precision-power": {"v3": 0.73, "v5": 0.92, "v6": 0.95, "v7": 0.97},
    "place": {"v3": 0.72, "v5": 0.81, "v6": 0.96, "v7": 0.76},
}


def _score(design, level: str, goals: int, policy: str):
    from studio.policies.factory import make_policy
    from studio.policies.place import task_for
    from studio.task.definition import TaskConfig
    from studio.task.metric import evaluate

    task = task_for(design, TaskConfig(level=level))
    return evaluate(task, make_policy(policy, task), goals=goals)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=16)
    parser.add_argument("--place-goals", type=int, default=16)
    parser.add_argument("--policy", action="append", default=[], metavar="PRESET=PATH")
    args = parser.parse_args()
    from studio.atomic import write_bytes_atomic
    from studio.design import PRESETS as DESIGNS
    from studio.task.metric import paired_difference

    policies = dict(p.split("=", 1) for p in args.policy)
    doc: dict = {"goals": args.goals, "place_goals": args.place_goals, "seed": 0,
                 "presets": {}, "paper_pose_results": PAPER}
    evs: dict = {}
    for name in PRESETS:
        row: dict = {}
        for level, goals in (("poses", args.goals), ("place", args.place_goals)):
            for who in ("scripted", *([policies[name]] if name in policies else [])):
                ev = _score(DESIGNS[name], level, goals, who)
                evs[(name, level, who == "scripted")] = ev
                key = level if who == "scripted" else f"{level}_policy"
                row[key] = {"policy": who, "auc": round(ev.auc, 2),
                            "auc_se": round(ev.auc_se, 2),
                            "success_at_zero": round(ev.success_at_zero, 3),
                            "per_object": {k: round(v, 1) for k, v in ev.per_object.items()},
                            "per_pose": ev.per_pose, "metric_version": ev.metric_version,
                            "wall_s": round(ev.wall_s, 1)}
                print(f"{name} {level} {who}: M {ev.auc:.1f} +- {ev.auc_se:.1f} "
                      f"S0 {ev.success_at_zero:.2f} ({ev.wall_s:.0f} s)", file=sys.stderr)
        doc["presets"][name] = row
    doc["paired_vs_v5"] = {
        f"{name}/{level}": paired_difference(evs[("v5", level, True)], evs[(name, level, True)])
        for name in PRESETS if name != "v5" for level in ("poses", "place")}
    write_bytes_atomic(OUT, (json.dumps(doc, indent=1) + "\n").encode())
    print(OUT)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
