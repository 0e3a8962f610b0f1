"""Score the presets' scripted grasps on the current metric and write
`benchmarks/results/metric_v2.json`: M +- SE, S(0) and per-object M for v3, v5, v6, v7 under
both force-onset variants, the thumb ablation of v5, v5 with its thumb in two corners of the
thumb box (paired differences), and v5 at five seeds.

Run: `python scripts/score_v2.py [--goals G]` (about 25 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from studio.atomic import write_bytes_atomic
from studio.design import PRESETS
from studio.policies.factory import make_policy
from studio.policies.place import task_for
from studio.task.definition import TaskConfig
from studio.task.metric import DEFAULT_GOALS, Evaluation, evaluate, paired_difference

OUT = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "metric_v2.json"
CORNERS = {"thumb_corner_a": {"thumb_x": -20.0, "thumb_y": 40.0, "thumb_yaw": -45.0},
           "thumb_corner_b": {"thumb_x": 45.0, "thumb_y": 5.0, "thumb_yaw": 45.0}}
S0_OBJECTS = ("sphere", "board", "ring", "cross3d")


def _score(design, config: TaskConfig, goals: int, seed: int = 0) -> Evaluation:
    task = task_for(design, config)
    return evaluate(task, make_policy("scripted", task), goals=goals, seed=seed)


def _row(ev: Evaluation) -> dict:
    at0 = ev.curves[ev.curves.force == 0.0]
    s0 = at0.groupby("object")["success"].mean()
    return {"auc": round(ev.auc, 2), "auc_se": round(ev.auc_se, 2),
            "success_at_zero": round(ev.success_at_zero, 3),
            "per_object": {k: round(v, 1) for k, v in ev.per_object.items()},
            "s0_per_object": {k: round(float(v), 3) for k, v in s0.items()},
            "wall_s": round(ev.wall_s, 1), "metric_version": ev.metric_version}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=DEFAULT_GOALS)
    args = parser.parse_args()
    t0 = time.perf_counter()
    doc: dict = {"goals": args.goals, "presets": {}, "onset0": {}}
    evs = {}
    for name in ("v3", "v5", "v6", "v7"):
        evs[name] = ev = _score(PRESETS[name], TaskConfig(), args.goals)
        doc["presets"][name] = _row(ev)
        print(name, doc["presets"][name]["auc"], "+-", doc["presets"][name]["auc_se"], flush=True)
        ev0 = _score(PRESETS[name], TaskConfig(force_onset_s=0.0), args.goals)
        doc["onset0"][name] = _row(ev0)
    v5 = PRESETS["v5"]
    doc["metric_version"] = evs["v5"].metric_version
    ablated = _score(v5, TaskConfig(ablate=("thumb",)), args.goals)
    doc["ablate_thumb_v5"] = _row(ablated)
    doc["paired"] = {f"v5->{n}": paired_difference(evs["v5"], evs[n]) for n in ("v3", "v6", "v7")}
    for label, change in CORNERS.items():
        ev = _score(dataclasses.replace(v5, **change, name=label), TaskConfig(), args.goals)
        doc[label] = {"parameters": change, **_row(ev),
                      "vs_v5": paired_difference(evs["v5"], ev)}
    doc["v5_seeds"] = {0: doc["presets"]["v5"]["auc"]}
    for seed in (1, 2, 3, 4):
        doc["v5_seeds"][seed] = round(_score(v5, TaskConfig(), args.goals, seed).auc, 2)
    doc["wall_s"] = round(time.perf_counter() - t0, 1)
    write_bytes_atomic(OUT, (json.dumps(doc, indent=2) + "\n").encode())
    print(f"wrote {OUT} in {doc['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
