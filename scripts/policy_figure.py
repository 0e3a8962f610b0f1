"""What an expert learned over its script, in one figure: S(F) of both, and per instance the
paired difference of M with its SE, the instances where the gate lets the correction act
marked.

    python scripts/policy_figure.py --design v5 --policy studio/policies/experts/v5.pt \
        [--goals 32] [--seed 0] [--out docs/images/v5-expert-learned.png] [--json FILE]

Both play the same episodes (the seed's): the per-instance differences are paired over goals.
Scores at the gate's own seed (1009) would be biased upward; seed 0 is the reports' seed.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--design", default="v5")
    p.add_argument("--policy", default="studio/policies/experts/v5.pt")
    p.add_argument("--goals", type=int, default=32)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="docs/images/v5-expert-learned.png")
    p.add_argument("--json", default=None, help="also write the figures' numbers here")
    p.add_argument("--from-json", default=None,
                   help="redraw from numbers --json wrote (no evaluation)")
    args = p.parse_args(argv)
    if args.from_json:
        _plot(json.loads(Path(args.from_json).read_text()), Path(args.out))
        return

    from studio.design import resolve_design
    from studio.policies.checkpoint import load_checkpoint, load_policy
    from studio.policies.factory import make_policy
    from studio.policies.place import task_for
    from studio.task.metric import evaluate, paired_difference

    task = task_for(resolve_design(args.design))
    expert = evaluate(task, load_policy(Path(args.policy), task), goals=args.goals,
                      seed=args.seed)
    script = evaluate(task, make_policy("scripted", task), goals=args.goals, seed=args.seed)
    record = load_checkpoint(Path(args.policy))[1]
    gate = record.get("gate") or {}
    on = set(gate.get("on") or [])
    chosen = (record.get("grasp_choice") or {}).get("choice") or {}
    rows = []
    for name in expert.per_instance:
        d = np.asarray(expert.per_instance_goal[name]) - np.asarray(script.per_instance_goal[name])
        se = float(d.std(ddof=1) / math.sqrt(d.size)) if d.size > 1 else math.nan
        rows.append({"instance": name, "expert": round(expert.per_instance[name], 3),
                     "script": round(script.per_instance[name], 3),
                     "diff": round(float(d.mean()), 3), "diff_se": round(se, 3),
                     "correction_on": name in on, "grasp_chosen": chosen.get(name)})
    pair = paired_difference(script, expert)
    doc = {"design": args.design, "policy": args.policy, "goals": args.goals, "seed": args.seed,
           "metric_version": expert.metric_version, "expert_auc": round(expert.auc, 3),
           "expert_auc_se": round(expert.auc_se, 3), "script_auc": round(script.auc, 3),
           "script_auc_se": round(script.auc_se, 3), "paired": pair,
           "curve": {"force": [float(f) for f in expert.curve.force],
                     "expert": [round(float(v), 4) for v in expert.curve.success],
                     "script": [round(float(v), 4) for v in script.curve.success]},
           "instances": rows}
    _plot(doc, Path(args.out))
    if args.json:
        Path(args.json).write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps({k: doc[k] for k in ("expert_auc", "script_auc", "paired")}, indent=2))


def _plot(doc: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110,
                               gridspec_kw={"width_ratios": [1, 1.5]})
    c = doc["curve"]
    a.plot(c["force"], c["script"], c="tab:gray", lw=1.5,
           label=f"script, M {doc['script_auc']:.1f} ± {doc['script_auc_se']:.1f} %")
    a.plot(c["force"], c["expert"], c="tab:blue", lw=1.5,
           label=f"expert, M {doc['expert_auc']:.1f} ± {doc['expert_auc_se']:.1f} %")
    a.set_xlabel("external force [N]")
    a.set_ylabel("success rate S(F)")
    a.set_ylim(0, 1)
    a.grid(alpha=0.3)
    p = doc["paired"]
    a.set_title(f"{doc['design']}: expert - script {p['diff']:+.2f} ± {p['diff_se']:.2f} "
                f"points (paired, {doc['goals']} goals, seed {doc['seed']})", fontsize=8)
    a.legend(fontsize=8, loc="lower left")
    rows = doc["instances"]
    x = np.arange(len(rows))
    colors = ["tab:blue" if r["correction_on"] else "tab:orange" if r.get("grasp_chosen")
              else "tab:gray" for r in rows]
    b.bar(x, [r["diff"] for r in rows], yerr=[2 * r["diff_se"] for r in rows], color=colors,
          capsize=2)
    b.axhline(0, c="k", lw=0.8)
    b.set_xticks(x, [r["instance"] for r in rows], rotation=70, fontsize=7)
    b.set_ylabel("M(expert) - M(script) [points], ±2 SE")
    b.set_title("per instance; blue: the gate lets the residual act; orange: a grasp the "
                "expert chose", fontsize=8)
    b.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)


if __name__ == "__main__":
    main()
