"""Measure where the presets' scripted grasps hold each benchmark object (palm frame).

For each preset (v3, v5, v6, v7) and instance, the planner's trials (`choose_grasps`) give the
object centre in the `palm_center` frame after a quiet hold, for every kept candidate grasp
that lifted it. Per instance, the grasp kind kept by the most presets is chosen (ties: a
thumb-opposed kind, wrap before pinch, before the scissor) and the goal centre is the median
of that kind's holds over the presets. The result is fixed in `studio/task/goal_region.py`
(the same for every design); this script is how it was made.
Run: `python scripts/goal_region.py [--json]`; it prints the table to paste there.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from studio.design import PRESETS
from studio.model.objects import INSTANCES
from studio.policies.scripted import choose_grasps

PREFERENCE = ("wrap", "pinch", "scissor")
"""Grasp kinds in the order ties are broken (thumb-opposed first)."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    holds: dict[str, list[tuple[str, str, tuple[float, float, float]]]] = {
        i.key: [] for i in INSTANCES}
    for name in ("v3", "v5", "v6", "v7"):
        for choice in choose_grasps(PRESETS[name]):
            for k in choice.kept:
                t = choice.trials[k]
                if t.lifted:
                    holds[choice.instance].append((name, t.kind, t.hold))
    table = {}
    for key, rows in holds.items():
        presets = {kind: {p for p, kd, _ in rows if kd == kind} for kind in PREFERENCE}
        kind = max(PREFERENCE, key=lambda k: (len(presets[k]), -PREFERENCE.index(k)))
        pts = np.array([h for _, kd, h in rows if kd == kind])
        centre = np.median(pts, axis=0) if len(pts) else np.full(3, np.nan)
        table[key] = {"kind": kind, "presets": sorted(presets[kind]),
                      "centre_mm": [round(1e3 * v, 1) for v in centre],
                      "holds": [{"preset": p, "kind": kd, "mm": [round(1e3 * v, 1) for v in h]}
                                for p, kd, h in rows]}
    if args.json:
        print(json.dumps(table, indent=1))
        return
    print("GOAL_CENTERS: dict[str, tuple[float, float, float]] = {")
    for key, row in table.items():
        x, y, z = (round(v * 1e-3, 4) for v in row["centre_mm"])
        print(f'    "{key}": ({x}, {y}, {z}),  # {row["kind"]}: {", ".join(row["presets"])}')
    print("}")


if __name__ == "__main__":
    main()
