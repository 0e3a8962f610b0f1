"""Measure where the presets' goal-pose grasps hold each benchmark object (palm frame).

For each preset (v3, v5, v6, v7), instance and goal pose, the goal-pose planner's choice
(`studio.policies.scripted.pose_grasps`) gives the object centre in the `palm_center` frame
after a quiet hold. Per instance and pose, the centre is the median over the presets whose
choice lifted the object with its orientation within tolerance of the pose (if none did,
over those whose choice lifted it; if none lifted it, the benchmark v2 grasp centre). The
result is fixed in `studio/task/pose_goals.py` (the same for every design); this script is
how it was made. Run: `python scripts/pose_goals.py [--json]`; it prints the table to paste.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from studio.design import PRESETS
from studio.model.objects import INSTANCES
from studio.policies.scripted import POSE_ROT_TOL, ScriptedGrasp, pose_errors
from studio.task.goal_region import GOAL_CENTERS
from studio.task.poses import POSES


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    found: dict[tuple[str, str], list[tuple[str, bool, tuple[float, float, float]]]] = {}
    for name in ("v3", "v5", "v6", "v7"):
        script = ScriptedGrasp.plan(PRESETS[name], level="poses")
        for inst, choice, rows in zip(INSTANCES, script.choices, script.pose_rows, strict=True):
            err = pose_errors(inst, choice.trials)
            labels = [t.label for t in choice.trials]
            for p, row in enumerate(rows):
                i = labels.index(script.poses[row].label)
                t = choice.trials[i]
                if t.lifted:
                    found.setdefault((inst.key, POSES[p]), []).append(
                        (name, bool(err[i, p] < POSE_ROT_TOL), t.hold))
    table: dict[str, dict] = {}
    for inst in INSTANCES:
        for pose in POSES:
            rows = found.get((inst.key, pose), [])
            good = [r for r in rows if r[1]] or rows
            centre = (np.median([r[2] for r in good], axis=0) if good
                      else np.asarray(GOAL_CENTERS[inst.key]))
            table[f"{inst.key}/{pose}"] = {
                "presets": [r[0] for r in good], "in_pose": bool(good and good[0][1]),
                "centre": [round(float(v), 4) for v in centre]}
    if args.json:
        print(json.dumps(table, indent=1))
        return
    print("POSE_CENTERS: dict[tuple[str, str], tuple[float, float, float]] = {")
    for key, row in table.items():
        inst, pose = key.split("/")
        x, y, z = row["centre"]
        how = ", ".join(row["presets"]) or "none lifted: the grasp centre"
        if row["presets"] and not row["in_pose"]:
            how += " (none in the pose)"
        print(f'    ("{inst}", "{pose}"): ({x}, {y}, {z}),  # {how}')
    print("}")


if __name__ == "__main__":
    main()
