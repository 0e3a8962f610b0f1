"""Re-score the stones of a `studio bench transfer` run three ways, on the bench's episodes.

For each target of `benchmarks/results/transfer.json`, each stone the chain visited is scored
with the policy it inherited (the source expert for stone 1, the previous stone's file after),
with the policy the stone kept (its file in the bench's `--out-dir`), and with the stone's own
scripted grasp (what a fresh residual starts from), all with the bench's goals and seed. It
says whether a chain stopped on its policies or on its hands. Writes
`benchmarks/results/transfer_stones.json`.
Run: `python scripts/transfer_stones.py --stones DIR` (DIR: the bench's `--out-dir`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "results" / "transfer.json"
OUT = ROOT / "benchmarks" / "results" / "transfer_stones.json"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--stones", type=Path, required=True,
                        help="the bench's --out-dir: one folder per target of stone_NN.pt")
    args = parser.parse_args()
    from tqdm import tqdm

    from studio.atomic import write_bytes_atomic
    from studio.bench.transfer import far_target
    from studio.design import HandDesign, resolve_design
    from studio.policies.builtin import ScriptedPolicy
    from studio.policies.checkpoint import load_policy
    from studio.policies.experts import POLICY_DIR
    from studio.policies.place import task_for
    from studio.search.transfer import stepping_stones
    from studio.task.metric import evaluate

    bench = json.loads(BENCH.read_text())
    source = resolve_design(bench["source"])
    expert = POLICY_DIR / bench["policy"].removeprefix("experts/")
    goals, seed = bench["eval_goals"], 0
    out: dict[str, object] = {"bench": "transfer.json", "eval_goals": goals, "seed": seed,
                              "q": bench["q"], "targets": {}}
    jobs = [(row["target"], k) for row in bench["targets"] for k in range(1, row["stones"] + 1)]
    for name in {n for n, _ in jobs}:
        if not (args.stones / name).is_dir():
            sys.exit(f"--stones {args.stones}: no folder {name!r} of stone policies")
    bar = tqdm(jobs, desc="stones", unit="stone")
    for name, k in bar:
        target = far_target(source) if name == "far" else resolve_design(name)
        unit = stepping_stones(source.normalized(), target.normalized(), bench["xi"])[k - 1]
        design = HandDesign.from_normalized(unit, fingertip=target.fingertip, name=f"stone{k}")
        task = task_for(design)
        parent = expert if k == 1 else args.stones / name / f"stone_{k - 1:02d}.pt"
        scores = {}
        for label, policy in (("inherited", load_policy(parent, task)),
                              ("kept", load_policy(args.stones / name / f"stone_{k:02d}.pt",
                                                   task)),
                              ("own_script", ScriptedPolicy(task))):
            ev = evaluate(task, policy, goals=goals, seed=seed)
            scores[label] = round(float(ev.auc), 2)
            scores[f"{label}_se"] = round(float(ev.auc_se), 2)
        bar.set_postfix_str(f"{name} stone {k}: {scores['inherited']:.1f} / "
                            f"{scores['kept']:.1f} / script {scores['own_script']:.1f}")
        out["targets"].setdefault(name, []).append({"stone": k, **scores})  # type: ignore[union-attr]
    write_bytes_atomic(OUT, (json.dumps(out, indent=2) + "\n").encode())
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
