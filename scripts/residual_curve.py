"""Learning curves of the two residual parametrizations on one design, same budget and seed.

`v1`: grasp-v1's residual (hand correction capped at 0.1 of the action range, one initial
log std of -1.0 for every action, actor output gain 0.01). `full`: today's (`RESIDUAL_SCALE`:
the hand's whole range; per-block noise `RESIDUAL_INIT_STD`; zero initial actor output). Both
are trained with `studio.learn.trainer.train_design` and scored by its learning-curve
evaluations (M at `eval_goals` goals, one seed, so points are paired across steps and across
the two runs). Each run checkpoints in `<out>/<name>.pt.train/`; running the script again
resumes what is unfinished. Writes `benchmarks/results/residual_curve.json` and `.png`.

Usage: python scripts/residual_curve.py [--design v5] [--budget quick] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
V1_SCALE = {"mount": 0.25, "hand": 0.1}


def _variant(name: str, design, budget: str, out: Path):
    from studio.learn.ppo import PPOConfig
    from studio.learn.trainer import read_train_config, resume, train_design

    path = out / f"{name}.pt"
    folder = path.with_name(path.name + ".train")
    if (folder / "state.pt").exists():
        meta = read_train_config(folder)
        print(f"{name}: resuming {folder}", file=sys.stderr)
        result = resume(folder, progress_fn=_progress(name))
        return result, meta
    ppo = None
    scale = None
    if name == "v1":
        ppo = replace(PPOConfig(), init_log_std=-1.0, actor_gain=0.01)
        scale = V1_SCALE
    result = train_design(design, path, budget, ppo=ppo, residual_scale=scale,
                          progress_fn=_progress(name))
    return result, read_train_config(folder)


def _progress(name: str):
    def show(p) -> None:
        auc = p.metrics.get("eval/auc")
        if auc is not None and math.isfinite(auc):
            print(f"{name}: {p.done:>9,} steps  M {auc:5.1f} %", file=sys.stderr, flush=True)
    return show


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default="v5")
    parser.add_argument("--budget", default="quick")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "residual_curve")
    args = parser.parse_args()
    from studio.atomic import write_bytes_atomic
    from studio.design import resolve_design

    design = resolve_design(args.design)
    args.out.mkdir(parents=True, exist_ok=True)
    doc: dict = {"design": design.name, "budget": args.budget, "variants": {}}
    for name in ("v1", "full"):
        result, meta = _variant(name, design, args.budget, args.out)
        points = [{k: m[k] for k in ("global_step", "eval/auc", "eval/auc_se",
                                     "eval/success_at_zero")}
                  for m in result.curve if "eval/auc" in m]
        doc["variants"][name] = {"residual_scale": meta["residual_scale"],
                                 "init_log_std": meta["ppo"]["init_log_std"],
                                 "actor_gain": meta["ppo"].get("actor_gain", 0.01),
                                 "steps": result.steps, "wall_s": round(result.wall_s, 1),
                                 "eval_goals": meta.get("eval_goals"), "points": points}
        doc["metric_version"] = meta["metric_version"]
    a, b = (doc["variants"][k]["points"] for k in ("v1", "full"))
    doc["final_difference"] = round(b[-1]["eval/auc"] - a[-1]["eval/auc"], 2)
    write_bytes_atomic(RESULTS / "residual_curve.json",
                       (json.dumps(doc, indent=2) + "\n").encode())
    import matplotlib

    matplotlib.use("Agg")
    import io

    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.4))
    for name, color in (("v1", "tab:gray"), ("full", "tab:green")):
        pts = doc["variants"][name]["points"]
        ax.errorbar([p["global_step"] for p in pts], [p["eval/auc"] for p in pts],
                    yerr=[p["eval/auc_se"] for p in pts], marker="o", capsize=3, color=color,
                    label={"v1": "hand cap 0.1 (grasp-v1)", "full": "hand cap 1.0 (now)"}[name])
    ax.set(xlabel="policy steps", ylabel="M [%] (+- SE)",
           title=f"{design.name}: residual over the scripted grasp")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    write_bytes_atomic(RESULTS / "residual_curve.png", buf.getvalue())
    print(json.dumps({k: doc[k] for k in ("design", "final_difference", "metric_version")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
