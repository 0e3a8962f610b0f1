"""How often racing drops a design that is not worse than its reference, and how soon it
drops one that is, measured on a run's confirmed designs (no simulation: their stored
per-goal M): `python scripts/race_error.py RUN_DIR [--batch 4] [--perms 200] [--json]`.

Every ordered pair (A, B) of designs confirmed at the run's seed and goal count plays A's race
against B on the same goal indices, in batches of `--batch`, under each drop rule, over
`--perms` random orders of the goals (goals are exchangeable episodes). Truth is the full
count's paired difference: a pair is "not worse" when mean(d) >= 0 over all goals, "worse"
when mean(d) + 2 SE(d) < 0. Reported per rule: the false-drop rate (not-worse pairs dropped),
the power (worse pairs dropped) and the mean goals a race ran.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
from scipy import stats

RULES = {
    "z2": lambda g: 2.0,  # the search's rule (race_z 2): mean + 2 SE < 0
    "t97.7": lambda g: float(stats.t.ppf(stats.norm.cdf(2.0), g - 1)),  # same level, t
}


def races(d: np.ndarray, batch: int, bound) -> tuple[bool, int]:
    """Sequential paired bound on per-goal differences `d` (G,): (dropped, goals run)."""
    for g in range(batch, d.size + 1, batch):
        x = d[:g]
        se = x.std(ddof=1) / math.sqrt(g)
        if x.mean() + bound(g) * se < 0.0:
            return True, g
    return False, d.size


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("run_dir")
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--perms", type=int, default=200)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    from studio.search.store import RunStore

    with RunStore.open(args.run_dir, readonly=True) as store:
        cfg = store.summary()["config"]
        des = store.designs()
    goals, seed = int(cfg["confirm_goals"]), int(cfg["seed"])
    rows = des[des.confirmed_per_goal.notna() & (des.confirmed_goals == goals)
               & (des.confirmed_seed == seed)]
    m = np.array([np.asarray(v, dtype=float)[:goals]
                  for v in rows.confirmed_per_goal])  # (n, G)
    rng = np.random.default_rng(0)
    orders = [rng.permutation(goals) for _ in range(args.perms)]
    out: dict[str, dict[str, float]] = {}
    for name, bound in RULES.items():
        tally = {"not_worse": [0, 0], "worse": [0, 0]}
        goals_run = []
        for a in range(len(m)):
            for b in range(len(m)):
                if a == b:
                    continue
                d = m[a] - m[b]
                se = d.std(ddof=1) / math.sqrt(goals)
                kind = ("not_worse" if d.mean() >= 0 else
                        "worse" if d.mean() + 2 * se < 0 else None)
                for o in orders:
                    dropped, g = races(d[o], args.batch, bound)
                    goals_run.append(g)
                    if kind is not None:
                        tally[kind][0] += int(dropped)
                        tally[kind][1] += 1
        rate = {k: round(v[0] / max(v[1], 1), 4) for k, v in tally.items()}
        out[name] = {"false_drop_rate": rate["not_worse"], "power": rate["worse"],
                     "mean_goals": round(float(np.mean(goals_run)), 2),
                     "pairs_not_worse": tally["not_worse"][1] // args.perms,
                     "pairs_worse": tally["worse"][1] // args.perms}
    doc = {"run_dir": str(args.run_dir), "designs": len(m), "goals": goals,
           "batch": args.batch, "perms": args.perms, "rules": out}
    print(json.dumps(doc, indent=2) if args.json else "\n".join(
        f"{k}: false drops {v['false_drop_rate']:.1%} of {v['pairs_not_worse']} not-worse "
        f"pairs, power {v['power']:.1%} of {v['pairs_worse']} worse pairs, "
        f"{v['mean_goals']:.1f} goals a race" for k, v in out.items()))


if __name__ == "__main__":
    main()
