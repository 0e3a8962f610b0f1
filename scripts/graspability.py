"""Graspability check: the lift rate of the scripted grasp on each benchmark instance.

    .venv/bin/python scripts/graspability.py --design v5 --tries 20

Each try puts the object at a random pose within 3 cm of the table centre and tells the
controller that pose with small errors (see `studio.policies.scripted.lift_rates`); the
controller runs each instance's chosen grasp. The report also lists, per instance, the grasp
kinds (scissor, wrap, pinch) whose planner trial lifted it, the chosen one and whether the
thumb touches the object. An instance that no grasp kind lifts would make the metric
meaningless for that design (docs/model.md, graspability).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from studio.design import resolve_design
from studio.errors import StudioError
from studio.policies.scripted import ScriptedGrasp, lift_rates, liftable


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default="v5", help="preset (v3, v5, v6, v7) or design file")
    parser.add_argument("--tries", type=int, default=20, help="randomized tries per instance")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--position-noise", type=float, default=0.003,
                        help="std of the controller's object position error [m]")
    parser.add_argument("--yaw-noise", type=float, default=0.05,
                        help="std of the controller's object yaw error [rad]")
    parser.add_argument("--actuation", choices=("joint", "tendon"), default="joint")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    try:
        design = resolve_design(args.design)
        start = time.perf_counter()
        rates = lift_rates(design, tries=args.tries, seed=args.seed,
                           position_noise=args.position_noise, yaw_noise=args.yaw_noise,
                           actuation=args.actuation)
        kinds = liftable(design)
        ctl = ScriptedGrasp.plan(design)
        chosen = {c.instance: c.trials[c.kept[0]] for c in ctl.choices}
    except StudioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - start
    if args.json:
        print(json.dumps({"design": design.name, "tries": args.tries, "rates": rates,
                          "mean": sum(rates.values()) / len(rates),
                          "liftable_by": kinds,
                          "chosen": {k: {"grasp": t.label, "thumb": t.thumb,
                                         "hold_mm": [round(1e3 * v, 1) for v in t.hold]}
                                     for k, t in chosen.items()},
                          "wall_s": round(wall, 2)}))
        return 0
    print(f"scripted lift rate, design {design.name}, {args.tries} tries per instance")
    for key, rate in rates.items():
        t = chosen[key]
        print(f"  {key:14s} {rate:6.0%}  {t.label:18s} thumb {'yes' if t.thumb else 'no ':3s}"
              f"  lifted by: {', '.join(kinds[key]) or '-'}")
    print(f"  {'mean':14s} {sum(rates.values()) / len(rates):6.0%}   ({wall:.1f} s)")
    never = [k for k, r in rates.items() if r == 0.0]
    if never:
        print(f"never lifted: {', '.join(never)}")
    unliftable = [k for k, v in kinds.items() if not v]
    if unliftable:
        print(f"no grasp kind lifts: {', '.join(unliftable)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
