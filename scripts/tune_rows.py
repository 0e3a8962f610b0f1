"""Does a stone's fine-tuning gain more with its rows where the gate is on (`tune_rows: gate`)?

For every stone a search run fine-tuned (`env_steps > 0` in its store), this fine-tunes the
policy the stone inherited again, with the same stone budget and seed, but with
`gate_focus` (`studio.learn.rows.gate_rows`: one row on each instance the inherited gate
has off, the rest on those it has on) and the inherited gate kept, as `tune_rows: gate`
does in a search. Both the inherited and the new policy are scored on the run's screening
episodes (its `eval_goals` and seed), paired. The run's own fine-tune (`tune_rows: all`) is
read from its events: its zero-shot and tuned M on the same episodes. A gate with nothing on
is not fine-tuned (no instance could change): 0 steps, a gain of 0.

Writes `benchmarks/results/tune_rows.json` after every stone (resumable: stones already in
it are skipped). Run: `python scripts/tune_rows.py --run-dir RUN [--limit N] [--work DIR]`
(tune_rows.json was measured on the standard run `checkpoints/search/standard`, in git
history at e14f7bc).
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "tune_rows.json"


def _stones(run: Path) -> list[dict]:
    """The fine-tuned stones of the run, each with the policy it inherited and the run's
    zero-shot and tuned M (its events)."""
    con = sqlite3.connect(f"file:{run / 'run.sqlite'}?mode=ro", uri=True)
    rows = {r[0]: r for r in con.execute(
        "select id, name, candidate_id, stone, source_id, parameters, policy, env_steps "
        "from designs")}
    by_stone = {(r[2], r[3]): r for r in rows.values() if r[2] is not None}
    events = {r[0]: json.loads(r[1]) for r in con.execute(
        "select design_id, data from events where kind = 'design' and data is not null")}
    out = []
    for r in sorted(rows.values()):
        if not r[7]:
            continue
        parent = by_stone[(r[2], r[3] - 1)] if r[3] > 1 else rows[r[4]]
        ev = events.get(r[0], {})
        out.append({"name": r[1], "stone": r[3], "parameters": json.loads(r[5]),
                    "inherited": str(run / parent[6]), "inherited_from": parent[1],
                    "all_zero_shot": ev.get("zero_shot_auc"), "all_tuned": ev.get("tuned_auc"),
                    "all_steps": int(r[7])})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--run-dir", type=Path, required=True, help="a finished search run")
    parser.add_argument("--limit", type=int, default=0, help="at most this many stones (0: all)")
    parser.add_argument("--work", type=Path, default=Path("/tmp/tune_rows"),
                        help="folder for the new stone policies")
    args = parser.parse_args()
    from tqdm import tqdm

    from studio.atomic import write_bytes_atomic
    from studio.design import HandDesign
    from studio.learn.budgets import BUDGETS
    from studio.learn.trainer import train_design
    from studio.policies.checkpoint import load_policy
    from studio.policies.place import task_for
    from studio.search.config import config_from_json
    from studio.search.transfer import gate_on, inherit_gate
    from studio.task.metric import evaluate, paired_difference

    config = config_from_json(json.loads((args.run_dir / "config.json").read_text()))
    t = config.transfer
    stones = _stones(args.run_dir)
    if args.limit:
        stones = stones[:args.limit]
    doc = json.loads(OUT.read_text()) if OUT.is_file() else {}
    if doc.get("run") != args.run_dir.name:
        doc = {"run": args.run_dir.name, "eval_goals": t.eval_goals, "seed": t.seed,
               "stone_budget": t.stone_budget,
               "stone_steps": BUDGETS[t.stone_budget].total_steps, "stones": []}
    done = {s["name"] for s in doc["stones"]}
    args.work.mkdir(parents=True, exist_ok=True)
    for s in tqdm([s for s in stones if s["name"] not in done], desc="stones", unit="stone"):
        t0 = time.perf_counter()
        design = HandDesign.from_parameters(s["parameters"], name=s["name"])
        task = task_for(design)
        base = evaluate(task, load_policy(s["inherited"], task), goals=t.eval_goals, seed=t.seed)
        on = gate_on(Path(s["inherited"]))
        row = {k: s[k] for k in ("name", "stone", "inherited_from", "all_zero_shot",
                                 "all_tuned", "all_steps")}
        row.update(gate_on=on, inherited=round(float(base.auc), 4))
        if on is not None and not on:
            row.update(gate_tuned=row["inherited"], gate_steps=0, gain=0.0, gain_se=0.0)
        else:
            out = args.work / f"{s['name']}.pt"
            result = train_design(design, out, t.stone_budget, init=s["inherited"],
                                  seed=t.seed + s["stone"], gate_focus=on is not None)
            inherit_gate(Path(s["inherited"]), out)
            tuned = evaluate(task, load_policy(out, task), goals=t.eval_goals, seed=t.seed)
            pair = paired_difference(base, tuned)
            row.update(gate_tuned=round(float(tuned.auc), 4), gate_steps=int(result.steps),
                       gain=round(float(pair["diff"]), 4), gain_se=round(float(pair["diff_se"]), 4))
        if row["all_tuned"] is not None and row["all_zero_shot"] is not None:
            row["all_gain"] = round(row["all_tuned"] - row["all_zero_shot"], 4)
        row["wall_s"] = round(time.perf_counter() - t0, 1)
        doc["stones"].append(row)
        gains = np.array([r["gain"] for r in doc["stones"]])
        alls = np.array([r["all_gain"] for r in doc["stones"] if "all_gain" in r])
        n = len(gains)
        doc["summary"] = {
            "stones": n,
            "gate_mean_gain": round(float(gains.mean()), 3),
            "gate_gain_se": round(float(gains.std(ddof=1) / np.sqrt(n)), 3) if n > 1 else None,
            "all_mean_gain": round(float(alls.mean()), 3) if alls.size else None,
            "all_gain_se": (round(float(alls.std(ddof=1) / np.sqrt(alls.size)), 3)
                            if alls.size > 1 else None),
            "gate_steps": int(sum(r["gate_steps"] for r in doc["stones"])),
            "all_steps": int(sum(r["all_steps"] for r in doc["stones"])),
            "improved": int(sum(r["gain"] > 0 for r in doc["stones"])),
        }
        write_bytes_atomic(OUT, (json.dumps(doc, indent=2) + "\n").encode())
    print(json.dumps(doc.get("summary"), indent=2))


if __name__ == "__main__":
    main()
