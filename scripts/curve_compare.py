"""Learning curves of two trainings of one design, side by side: M and its paired difference
to the script at each learning-curve evaluation (`studio train`'s `curve.csv`: M at its
`eval_goals`, one seed, so the points pair across steps and across the two runs).

Writes a PNG and prints a markdown table of the evaluations.

Usage: python scripts/curve_compare.py NAME=CURVE.csv NAME=CURVE.csv --out PNG
e.g.   python scripts/curve_compare.py \
         shipped=studio/policies/experts/v5.pt.record/curve.csv \
         hand-noise=checkpoints/experts/variants/v5-hand0.05.pt.train/curve.csv \
         --out docs/images/v5-hand-noise-curves.png
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import pandas as pd

COLUMNS = ["global_step", "eval/auc", "eval/auc_se", "eval/vs_script", "eval/vs_script_se"]


def evaluations(path: Path) -> pd.DataFrame:
    """The rows of a curve.csv that carry an evaluation."""
    frame = pd.read_csv(path)
    missing = [c for c in COLUMNS if c not in frame.columns]
    if missing:
        raise SystemExit(f"{path}: no column {missing}; expected a `studio train` curve.csv")
    return frame.dropna(subset=["eval/auc"])[COLUMNS].reset_index(drop=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("curves", nargs=2, metavar="NAME=CURVE.csv")
    parser.add_argument("--out", required=True, help="PNG to write")
    args = parser.parse_args(argv)
    runs = {}
    for spec in args.curves:
        name, sep, path = spec.partition("=")
        if not sep or not Path(path).is_file():
            print(f"{spec!r}: expected NAME=CURVE.csv with an existing file", file=sys.stderr)
            return 2
        runs[name] = evaluations(Path(path))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from studio.atomic import write_bytes_atomic

    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.6), dpi=110)
    for name, ev in runs.items():
        steps = ev["global_step"] / 1e6
        axes[0].errorbar(steps, ev["eval/auc"], yerr=ev["eval/auc_se"], marker="o", ms=3,
                         capsize=2, label=name)
        axes[1].errorbar(steps, ev["eval/vs_script"], yerr=ev["eval/vs_script_se"], marker="o",
                         ms=3, capsize=2, label=name)
    axes[0].set_ylabel("M [%] (learning-curve goals)")
    axes[1].set_ylabel("paired difference to the script [points]")
    axes[1].axhline(0.0, c="gray", lw=0.8)
    for ax in axes:
        ax.set_xlabel("policy steps [millions]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    write_bytes_atomic(Path(args.out), buf.getvalue())

    names = list(runs)
    print("| steps | " + " | ".join(f"{n}: M / vs script" for n in names) + " |")
    print("|---|" + "---|" * len(names))
    merged = runs[names[0]].merge(runs[names[1]], on="global_step", how="outer",
                                  suffixes=("_a", "_b")).sort_values("global_step")
    for _, r in merged.iterrows():
        cells = []
        for s in ("_a", "_b"):
            m, d, se = r[f"eval/auc{s}"], r[f"eval/vs_script{s}"], r[f"eval/vs_script_se{s}"]
            cells.append("-" if pd.isna(m) else f"{m:.1f} / {d:+.2f} ± {se:.2f}")
        print(f"| {int(r['global_step']):,} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
