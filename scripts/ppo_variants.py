"""Does a PPO setting let the residual improve on v5's script? Short trainings side by side.

Each variant trains the default residual over the scripted grasp on v5 for the `stone` budget
(300k policy steps, 144 rows, seed 0) with one PPO setting changed, and reports the mean
training return and success rate of the first and last quarter of its iterations, the
learning rate and KL along the way, and the mean exploration std at the end; the results go
to `benchmarks/results/ppo_variants.json`. A setting that lets PPO improve on the script
raises the last quarter above the first. Variants: `default`, `kl05` (target KL 0.05),
`lrfix` (learning rate fixed at 3e-4), `std3x` (3x the initial noise), `warm10` (critic
alone for 10 iterations), `warm10kl05`.
Run: `python scripts/ppo_variants.py [VARIANT ...]` (one training at a time, a few minutes
each; checkpoints in runs/ppo_variants/).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "ppo_variants.json"
VARIANTS = ("default", "kl05", "lrfix", "std3x", "warm10", "warm10kl05")


def _config(name: str, base):
    changes = {"default": {}, "kl05": {"target_kl": 0.05},
               "lrfix": {"lr": 3e-4, "lr_range": (3e-4, 3e-4)},
               "std3x": {"init_log_std": float(np.log(3.0))},  # log std in act_units
               "warm10": {"critic_warmup": 10},
               "warm10kl05": {"critic_warmup": 10, "target_kl": 0.05}}[name]
    return replace(base, **changes), changes


def run(name: str) -> dict:
    from studio.design import resolve_design
    from studio.learn.trainer import default_ppo, train_design
    from studio.policies.place import task_for

    design = resolve_design("v5")
    ppo, changes = _config(name, default_ppo("scripted", task_for(design).layout))
    t0 = time.perf_counter()
    out = ROOT / "runs" / "ppo_variants" / f"{name}.pt"
    result = train_design(design, out, "stone", ppo=ppo)
    rows = [m for m in result.curve if "charts/learning_rate" in m]
    ret = np.array([m["charts/episodic_return"] for m in rows])
    succ = np.array([m["charts/success_rate"] for m in rows])
    q = max(1, len(rows) // 4)
    return {"changes": {k: list(v) if isinstance(v, tuple) else v for k, v in changes.items()},
            "steps": result.steps, "wall_s": round(time.perf_counter() - t0, 1),
            "return_first_quarter": round(float(np.nanmean(ret[:q])), 1),
            "return_last_quarter": round(float(np.nanmean(ret[-q:])), 1),
            "success_first_quarter": round(float(np.nanmean(succ[:q])), 3),
            "success_last_quarter": round(float(np.nanmean(succ[-q:])), 3),
            "learning_rate": [float(f"{m['charts/learning_rate']:.2e}") for m in rows[::8]],
            "approx_kl": [round(m["losses/approx_kl"], 3) for m in rows[::8]],
            "std_end": round(rows[-1]["losses/std"], 3)}


def main() -> int:
    from studio.atomic import write_bytes_atomic

    names = sys.argv[1:] or list(VARIANTS)
    bad = [n for n in names if n not in VARIANTS]
    if bad:
        print(f"unknown variant {bad[0]!r}; allowed: {', '.join(VARIANTS)}", file=sys.stderr)
        return 2
    doc = json.loads(OUT.read_text()) if OUT.exists() else {"design": "v5", "budget": "stone",
                                                            "seed": 0, "variants": {}}
    for name in names:
        doc["variants"][name] = run(name)
        print(name, json.dumps(doc["variants"][name]), file=sys.stderr, flush=True)
        write_bytes_atomic(OUT, (json.dumps(doc, indent=1) + "\n").encode())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
