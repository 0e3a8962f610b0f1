"""Score the shipped experts and their scripted bases; write the README's table and S(F) plot.

    .venv/bin/python scripts/expert_report.py [--designs v3,v5,v6,v7] [--goals 8]

For each preset this runs the full metric (18 instances x 11 forces x `goals`, seed 0) of its
shipped expert (studio/policies/experts/<preset>.pt; a preset without one plays its nearest seed's
expert, transferred as the studio does) and of the scripted grasp it is a residual of; writes
`studio/policies/experts/<preset>.metric.json` (the `studio evaluate --json`
document of the expert, plus the script's), `studio/policies/experts/sf_curves.png` (S(F) of every
expert, the scripts dashed) and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import io
import json
import sys

from studio.atomic import write_bytes_atomic
from studio.design import PRESETS
from studio.errors import StudioError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designs", default="v3,v5,v6,v7")
    parser.add_argument("--goals", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        rows = _score(args.designs.split(","), args.goals, args.seed)
    except StudioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print("| design | policy | training steps | S(0) | M [%] | " +
          " | ".join(rows[0]["expert"]["per_object"]) + " |")
    print("|---|---|---|---|---|" + "---|" * len(rows[0]["expert"]["per_object"]))
    for r in rows:
        for label, doc in ((r["label"], r["expert"]), ("scripted base", r["scripted"])):
            objs = " | ".join(f"{v:.1f}" for v in doc["per_object"].values())
            steps = f"{r['steps']:,}" if label != "scripted base" else "-"
            print(f"| {r['design']} | {label} | {steps} | {doc['success_at_zero']:.2f} | "
                  f"{doc['auc']:.1f} | {objs} |")
    return 0


def _score(designs: list[str], goals: int, seed: int) -> list[dict]:
    import torch
    from tqdm import tqdm

    from studio.policies.builtin import ScriptedPolicy
    from studio.policies.experts import POLICY_DIR, nearest_seed_policy, shipped
    from studio.policies.factory import make_policy
    from studio.task.env import Task
    from studio.task.metric import evaluate

    experts = shipped()
    if not experts:
        raise StudioError("no shipped expert (train one with scripts/train_experts.sh v5)")
    rows = []
    for name in tqdm(designs, desc="designs", file=sys.stderr):
        task = Task.for_design(PRESETS[name])
        # a design without an expert of its own plays its nearest seed's (as the studio does)
        own = name in experts
        path = experts[name] if own else nearest_seed_policy(PRESETS[name])
        assert path is not None
        expert = evaluate(task, make_policy(str(path), task), goals=goals, seed=seed)
        script = evaluate(task, ScriptedPolicy(task), goals=goals, seed=seed)
        doc = torch.load(path, weights_only=True)
        steps = int(doc.get("training", {}).get("steps", 0))
        out = {**expert.to_json(), "design": name, "policy": path.name, "own_expert": own,
               "training": doc.get("training", {}), "scripted_base": script.to_json()}
        write_bytes_atomic(POLICY_DIR / f"{name}.metric.json",
                           (json.dumps(out, indent=2) + "\n").encode())
        rows.append({"design": name, "steps": steps, "expert": expert.to_json(),
                     "scripted": script.to_json(),
                     "label": "expert" if own else f"{path.stem} expert, transferred"})
    _plot(rows, POLICY_DIR / "sf_curves.png")
    return rows


def _plot(rows: list[dict], path) -> None:  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for k, r in enumerate(rows):
        color = f"C{k}"
        for doc, style, label in ((r["expert"], "-", f"{r['design']} {r['label']}"),
                                  (r["scripted"], "--", f"{r['design']} scripted base")):
            f = [c["force"] for c in doc["curve"]]
            s = [c["success"] for c in doc["curve"]]
            ax.plot(f, s, style, color=color, marker="o" if style == "-" else None, ms=3,
                    label=f"{label} (M {doc['auc']:.1f} %)")
    ax.set(xlabel="external force F [N]", ylabel="success rate S(F)", ylim=(0, 1),
           title="S(F) of the shipped experts, grasp level, 18 instances")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())


if __name__ == "__main__":
    sys.exit(main())
