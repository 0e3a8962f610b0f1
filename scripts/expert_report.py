"""Score the shipped experts against their scripted bases; write the metric files, the README's
table and the S(F) plot.

    .venv/bin/python scripts/expert_report.py [--designs v3,v5,v6,v7] [--goals 32] [--seed 0]
    .venv/bin/python scripts/expert_report.py --from-evaluate v5=FILE.json
    .venv/bin/python scripts/expert_report.py --level poses --from-evaluate v5=FILE.json
    .venv/bin/python scripts/expert_report.py --tables-only

For each preset this runs the full metric (18 instances x 11 forces x `goals`, seed 0) of its
shipped expert (studio/policies/experts/<preset>.pt) and of the scripted grasp it is a
residual of, on the same episodes, and writes `studio/policies/experts/<preset>.metric.json`:
the `studio evaluate --json --against scripted` document of the expert (its `against` block
holds the script's scores and the paired difference M(expert) - M(script) with its SE), plus
its training record and gate. `--from-evaluate NAME=FILE` takes such a document already
measured (`studio evaluate --design NAME --policy studio/policies/experts/NAME.pt --against
scripted --json > FILE`) instead of measuring it again. Then it redraws
`studio/policies/experts/sf_curves.png` (S(F) of every expert with a current metric file, the
scripts dashed) and prints two Markdown tables: each expert against its script, and the
paired differences between the presets' experts (from their per-goal M: every design plays
the same episodes at a seed). `--level poses` does the same for the goal-pose experts
(studio/policies/experts/poses/: metric files and the first table; no plot).
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path
from typing import Any

from studio.atomic import write_bytes_atomic
from studio.design import PRESETS
from studio.errors import StudioError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designs", default="v3,v5,v6,v7")
    parser.add_argument("--goals", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--from-evaluate", action="append", default=[], metavar="NAME=FILE")
    parser.add_argument("--level", choices=("grasp", "poses"), default="grasp",
                        help="the experts' level: grasp (studio/policies/experts/) or poses "
                             "(its poses/ folder)")
    parser.add_argument("--tables-only", action="store_true",
                        help="measure nothing, write nothing: print the tables of the metric "
                             "files there are")
    args = parser.parse_args(argv)
    try:
        level = args.level
        if args.tables_only:
            _table(_current(level))
            _between(_current(level))
            return 0
        if args.from_evaluate:
            for item in args.from_evaluate:
                name, _, file = item.partition("=")
                doc = json.loads(Path(file).read_text("utf-8"))
                _write(name, _checked(name, doc, level), level)
        else:
            for name in args.designs.split(","):
                _write(name, _measure(name, args.goals, args.seed, level), level)
        docs = _current(level)
    except (StudioError, OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    _table(docs)
    _between(docs)
    if level == "grasp":
        _plot(docs, _policy_dir() / "sf_curves.png")
    return 0


def _policy_dir(level: str = "grasp") -> Path:
    """The folder of the shipped experts of `level` (grasp: POLICY_DIR; poses: its poses/)."""
    from studio.policies.experts import POLICY_DIR

    return POLICY_DIR if level == "grasp" else POLICY_DIR / level


def _measure(name: str, goals: int, seed: int, level: str) -> dict[str, Any]:
    from studio.commands.evaluate import run

    path = _policy_dir(level) / f"{name}.pt"
    if not path.is_file():
        raise StudioError(f"no shipped expert {path} (train one: docs/policies.md)")
    ns = argparse.Namespace(
        design=name, policy=str(path), against="scripted", level=level, pose=None,
        actuation="joint", object=None, scale=None, goals=goals, forces="11",
        force_onset=3.0, ablate=None, seed=seed, threads=None, json=True, no_progress=False)
    buf = io.StringIO()
    ns.json_stream = buf  # where print_json writes the document
    run(ns)
    return _checked(name, json.loads(buf.getvalue()), level)


def _checked(name: str, doc: dict[str, Any], level: str) -> dict[str, Any]:
    import torch

    from studio.task.definition import TaskConfig

    if doc.get("design") != name or (doc.get("against") or {}).get("policy") != "scripted":
        raise StudioError(f"the document for {name} is not `studio evaluate --design {name} "
                          f"--against scripted --json`")
    version = TaskConfig(level=level).metric_version
    if doc.get("metric_version") != version:
        raise StudioError(f"the document for {name} was measured under "
                          f"{doc.get('metric_version')!r}, not {version!r}")
    path = _policy_dir(level) / f"{name}.pt"
    ckpt = torch.load(path, weights_only=True)
    gate = ckpt.get("gate") or {}
    choice = (ckpt.get("grasp_choice") or {}).get("choice") or {}
    return {**doc, "policy": path.name, "training": ckpt.get("training", {}),
            "gate_on": list(gate.get("on", [])), "gate_seed": gate.get("seed"),
            "grasp_choice": dict(choice)}


def _write(name: str, doc: dict[str, Any], level: str) -> None:
    write_bytes_atomic(_policy_dir(level) / f"{name}.metric.json",
                       (json.dumps(doc, indent=2) + "\n").encode())


def _current(level: str = "grasp") -> list[dict[str, Any]]:
    """The metric files of the presets at `level` measured under its current metric (with
    `against`)."""
    from studio.task.definition import TaskConfig

    docs = []
    for name in PRESETS:
        p = _policy_dir(level) / f"{name}.metric.json"
        if p.is_file():
            doc = json.loads(p.read_text("utf-8"))
            if (doc.get("metric_version") == TaskConfig(level=level).metric_version
                    and "against" in doc):
                docs.append(doc)
    return docs


def _table(docs: list[dict[str, Any]]) -> None:
    print("| design | expert M [%] | script M [%] | paired diff | in SE | S(0) expert / "
          "script | training steps | wall [s] | grasp choice | correction on |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for d in docs:
        a, p, t = d["against"], d["against"]["paired"], d["training"]
        z = p["diff"] / p["diff_se"] if p.get("diff_se") else float("nan")
        flag = "" if z > 3 else " (not above 3 SE)"
        choice = ", ".join(f"{k}: {v}" for k, v in (d.get("grasp_choice") or {}).items())
        print(f"| {d['design']} | {d['auc']:.1f} +- {d['auc_se']:.1f} | {a['auc']:.1f} +- "
              f"{a['auc_se']:.1f} | {p['diff']:+.2f} +- {p['diff_se']:.2f} | {z:.1f}{flag} | "
              f"{d['success_at_zero']:.2f} / {a['success_at_zero']:.2f} | "
              f"{int(t.get('steps', 0)):,} | {float(t.get('wall_s', 0)):.0f} | "
              f"{choice or '-'} | {', '.join(d['gate_on']) or '-'} |")


def _between(docs: list[dict[str, Any]]) -> None:
    """Paired differences M(B) - M(A) between the presets' experts, from the per-goal M of
    their metric files (every design plays the same episodes at a seed and goal count)."""
    import numpy as np

    from studio.task.auc import mean_se

    print("\n| A | B | M(B) - M(A) | SE | in SE |")
    print("|---|---|---|---|---|")
    for i, a in enumerate(docs):
        for b in docs[i + 1:]:
            if (a["seed"], a["goals"]) != (b["seed"], b["goals"]):
                continue  # not the same episodes: no paired difference
            diff, se = mean_se(np.asarray(b["per_goal"]) - np.asarray(a["per_goal"]))
            ratio = f"{diff / se:+.1f}" if se > 0 else "-"
            print(f"| {a['design']} | {b['design']} | {diff:+.2f} | {se:.2f} | {ratio} |")


def _plot(docs: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for k, d in enumerate(docs):
        color = f"C{k}"
        for doc, style, label in ((d, "-", f"{d['design']} expert"),
                                  (d["against"], "--", f"{d['design']} scripted base")):
            f = [c["force"] for c in doc["curve"]]
            s = [c["success"] for c in doc["curve"]]
            ax.plot(f, s, style, color=color, marker="o" if style == "-" else None, ms=3,
                    label=f"{label} (M {doc['auc']:.1f} %)")
    ax.set(xlabel="external force F [N]", ylabel="success rate S(F)", ylim=(0, 1),
           title="S(F) of the shipped experts and their scripts, grasp level")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())


if __name__ == "__main__":
    sys.exit(main())
