"""Measure the GA's mutation range theta_M: feasibility, repair, reach and fitness spread.

Three parts, all with common random numbers (one generator seeded with `--seed` per pool and
theta, so the children of two thetas share parents, masks and noise directions):

1. **children**: for each theta, `--children` children of `propose` from the pool {v3, v5}
   and from {v3, v5, v6, v7} (fingertip: the first parent's), each checked for overlapping
   fingers and repaired (`studio.search.repair`): the fraction feasible before and after
   repair, the child's and the repaired design's normalized distance from the nearest pool
   design, the distance the repair moved, interference checks per child, wall time.
2. **reach**: a geometry-only GA from {v3, v5}: `--generations` generations of 8 children,
   each repaired and pooled (every one: an upper bound, the search pools only stones that
   pass q); per generation the distance of its children from the nearest seed.
3. **fitness**: for theta in 0.05, 0.1, 0.2, 0.3, `--mutants` repaired mutants of v5 (flat
   tip), each scored with the scripted policy at `--goals` goals and `--seed`, paired per goal
   with v5's own scripted score on the same episodes (`paired_difference`): per theta the
   mean difference, the SD of the differences across mutants and their typical (RMS) SE.

Writes `benchmarks/results/theta_m.json` after each part. Run (about 10 minutes on 2 shared
cores): `nice -n 15 python scripts/theta_m.py [--children 200] [--mutants 6] [--goals 4]`.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "theta_m.json"
THETAS = (0.05, 0.1, 0.15, 0.2, 0.3)
FITNESS_THETAS = (0.05, 0.1, 0.2, 0.3)
POOLS = {"v3+v5": ("v3", "v5"), "v3+v5+v6+v7": ("v3", "v5", "v6", "v7")}
FAR = 0.2  # distance from the seeds a search should reach within a few generations


def _stats(x: list[float]) -> dict[str, float | None]:
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        return {"mean": None, "median": None, "max": None}
    return {"mean": round(float(a.mean()), 4), "median": round(float(np.median(a)), 4),
            "max": round(float(a.max()), 4)}


def children(names: tuple[str, ...], theta: float, n: int, seed: int) -> dict[str, Any]:
    """Part 1 for one pool and theta."""
    from studio.design import PRESETS
    from studio.search.operators import propose
    from studio.search.repair import repair

    pool = np.array([PRESETS[k].normalized() for k in names])  # (P, D)
    rng = np.random.default_rng(seed)
    rows = []
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        p = propose(pool, theta, rng)
        tip = PRESETS[names[p.parents[0]]].fingertip
        r = repair(p.vector, tip, pool)
        rows.append({"before": r.before.feasible, "after": r.feasible, "method": r.method,
                     "child_dist": float(np.min(np.linalg.norm(pool - p.vector, axis=1))),
                     "final_dist": float(np.min(np.linalg.norm(pool - r.vector, axis=1))),
                     "moved": r.distance, "checks": r.checks})
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    repaired = [r for r in rows if not r["before"] and r["after"]]
    return {
        "pool": "+".join(names), "theta_M": theta, "children": n,
        "feasible_before": round(float(np.mean([r["before"] for r in rows])), 4),
        "feasible_after": round(float(np.mean([r["after"] for r in rows])), 4),
        "methods": {m: sum(r["method"] == m and (m != "none" or r["after"]) for r in rows)
                    for m in ("none", "spread", "segment")},
        "unrepaired": sum(not r["after"] for r in rows),
        "child_distance": _stats([r["child_dist"] for r in rows]),
        "final_distance": _stats([r["final_dist"] for r in rows if r["after"]]),
        "far_after": round(float(np.mean([r["after"] and r["final_dist"] >= FAR
                                          for r in rows])), 4),
        "repair_moved": _stats([r["moved"] for r in repaired]),
        "checks_per_child": round(float(np.mean([r["checks"] for r in rows])), 3),
        "checks_max": int(max(r["checks"] for r in rows)),
        "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
    }


def reach(theta: float, generations: int, per_generation: int, seed: int) -> dict[str, Any]:
    """Part 2 for one theta: distance from the seeds {v3, v5} generation by generation."""
    from studio.design import PRESETS
    from studio.search.operators import propose
    from studio.search.repair import repair

    seeds = np.array([PRESETS[k].normalized() for k in ("v3", "v5")])
    pool, tips = list(seeds), [PRESETS["v3"].fingertip, PRESETS["v5"].fingertip]
    rng = np.random.default_rng(seed)
    out = []
    for g in range(1, generations + 1):
        now = np.array(pool)
        dist = []
        for _ in range(per_generation):
            p = propose(now, theta, rng)
            r = repair(p.vector, tips[p.parents[0]], now)  # type: ignore[arg-type]
            if r.feasible:
                pool.append(r.vector)
                tips.append(tips[p.parents[0]])
                dist.append(float(np.min(np.linalg.norm(seeds - r.vector, axis=1))))
        out.append({"generation": g, "pooled": len(dist), **_stats(dist),
                    "far": round(float(np.mean([d >= FAR for d in dist])), 4) if dist else 0.0})
    return {"theta_M": theta, "seed": seed, "generations": out}


def fitness(theta: float, mutants: int, goals: int, seed: int, base: Any) -> dict[str, Any]:
    """Part 3 for one theta: repaired mutants of v5 scored against v5, paired per goal."""
    from studio.design import PRESETS, HandDesign
    from studio.policies.factory import make_policy
    from studio.policies.place import task_for
    from studio.search.operators import propose
    from studio.search.repair import repair
    from studio.task.metric import evaluate, paired_difference

    v5 = PRESETS["v5"]
    pool = v5.normalized()[None, :]  # (1, D): parents (v5, v5), crossover is v5 itself
    rng = np.random.default_rng(seed)
    rows = []
    t0 = time.perf_counter()
    while len(rows) < mutants:
        r = repair(propose(pool, theta, rng).vector, "flat", pool)
        if not r.feasible or np.allclose(r.vector, pool[0]):
            continue  # unrepaired, or repaired all the way back to v5: not a mutant
        design = HandDesign.from_normalized(r.vector, "flat", name=f"m{len(rows)}")
        task = task_for(design)
        ev = evaluate(task, make_policy("scripted", task), goals=goals, seed=seed, nthread=1)
        pair = paired_difference(base, ev)
        rows.append({"distance": round(float(np.linalg.norm(r.vector - pool[0])), 4),
                     "method": r.method, "auc": round(float(ev.auc), 4),
                     "diff": pair["diff"], "diff_se": pair["diff_se"]})
    d = np.array([r["diff"] for r in rows])
    se = np.array([r["diff_se"] for r in rows], dtype=float)
    sd, rms = float(d.std(ddof=1)), float(np.sqrt(np.mean(se ** 2)))
    return {
        "theta_M": theta, "mutants": rows,
        "mean_diff": round(float(d.mean()), 3),
        "mean_diff_se": round(sd / np.sqrt(d.size), 3),
        "sd_diff": round(sd, 3), "rms_se": round(rms, 3),
        "signal_fraction": round(max(0.0, 1.0 - rms ** 2 / sd ** 2), 3) if sd > 0 else 0.0,
        "beyond_2se": int(np.sum(np.abs(d) > 2 * se)),
        "mean_distance": round(float(np.mean([r["distance"] for r in rows])), 4),
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def _write(doc: dict[str, Any]) -> None:
    from studio.atomic import write_bytes_atomic

    write_bytes_atomic(OUT, (json.dumps(doc, indent=2) + "\n").encode())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--children", type=int, default=200, help="children per pool and theta")
    parser.add_argument("--generations", type=int, default=5, help="generations of part 2")
    parser.add_argument("--reach-seeds", type=int, default=3, help="GA seeds of part 2")
    parser.add_argument("--mutants", type=int, default=6, help="mutants of v5 per theta")
    parser.add_argument("--goals", type=int, default=4, help="goals of each scripted score")
    parser.add_argument("--seed", type=int, default=0, help="generator and evaluation seed")
    parser.add_argument("--skip-fitness", action="store_true", help="parts 1 and 2 only")
    args = parser.parse_args()
    import mujoco

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True, check=False).stdout.strip()
    doc: dict[str, Any] = {
        "command": "nice -n 15 python scripts/theta_m.py " + " ".join(
            f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items()
            if not isinstance(v, bool)),
        "commit": commit, "mujoco": mujoco.__version__, "seed": args.seed,
        "far": FAR, "children": [], "reach": [], "fitness": None,
    }
    for names in POOLS.values():
        for theta in THETAS:
            doc["children"].append(children(names, theta, args.children, args.seed))
            print(json.dumps(doc["children"][-1]))
    _write(doc)
    for theta in THETAS:
        for s in range(args.reach_seeds):
            doc["reach"].append(reach(theta, args.generations, 8, args.seed + s))
        print(theta, [g["median"] for g in doc["reach"][-1]["generations"]])
    _write(doc)
    if args.skip_fitness:
        return
    from studio.design import PRESETS
    from studio.policies.factory import make_policy
    from studio.policies.place import task_for
    from studio.task.metric import evaluate

    t0 = time.perf_counter()
    task = task_for(PRESETS["v5"])
    base = evaluate(task, make_policy("scripted", task), goals=args.goals, seed=args.seed,
                    nthread=1)
    doc["fitness"] = {"goals": args.goals, "seed": args.seed, "policy": "scripted",
                      "v5_auc": round(float(base.auc), 4), "v5_auc_se": round(base.auc_se, 4),
                      "v5_wall_s": round(time.perf_counter() - t0, 1), "thetas": []}
    for theta in FITNESS_THETAS:
        doc["fitness"]["thetas"].append(fitness(theta, args.mutants, args.goals, args.seed,
                                                base))
        print(json.dumps({k: v for k, v in doc["fitness"]["thetas"][-1].items()
                          if k != "mutants"}))
        _write(doc)


if __name__ == "__main__":
    main()
