"""The learning curve of a training: its evaluation points, its CSV and its PNG."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from studio.atomic import write_bytes_atomic

__all__ = ["EVAL_SEED", "evaluate_point", "script_point", "write_curve"]


EVAL_SEED = 0
"""Episode seed of the learning curve's evaluations (one seed: the points are paired)."""


def evaluate_point(task: Any, model: Any, meta: dict[str, Any], steps: int,
                   goals: int, script: Any = None) -> dict[str, float]:
    """M of the training's deterministic policy now, as a learning-curve row; with `script`
    (the base's Evaluation on the same episodes, `script_point`) also M - M(script) and its
    paired SE (`eval/vs_script`, `eval/vs_script_se`)."""
    from studio.policies.checkpoint import PPOPolicy
    from studio.task.metric import evaluate, paired_difference

    doc = {"base": meta.get("base", "none"), "residual_scale": meta.get("residual_scale"),
           "grasp_choice": meta.get("grasp_choice")}
    ev = evaluate(task, PPOPolicy(task.layout, model, doc, task), goals=goals, seed=EVAL_SEED)
    row = {"global_step": float(steps), "eval/auc": float(ev.auc),
           "eval/auc_se": float(ev.auc_se), "eval/success_at_zero": float(ev.success_at_zero)}
    if script is not None:
        d = paired_difference(script, ev)
        row["eval/vs_script"] = float(d["diff"])
        row["eval/vs_script_se"] = float(d["diff_se"] if d["diff_se"] is not None else "nan")
    return row


def script_point(task: Any, meta: dict[str, Any], goals: int) -> Any:
    """The base controller's Evaluation on the learning curve's episodes (None without a
    base), so each curve point of a residual is paired with its script: the planner's, even
    when the training has a grasp choice, so a curve shows what the policy (choice included)
    adds over the script it is reported against."""
    from studio.policies.residual import base_policy
    from studio.task.metric import evaluate

    base = base_policy(meta.get("base", "none"), task)
    return None if base is None else evaluate(task, base, goals=goals, seed=EVAL_SEED)


def write_curve(curve: list[dict[str, float]], folder: Path) -> None:
    """The learning curve as CSV and PNG (success rate and return against steps)."""
    import pandas as pd

    if not curve:
        return
    df = pd.DataFrame(curve)
    write_bytes_atomic(folder / "curve.csv", df.to_csv(index=False).encode())
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    evals = df.dropna(subset=["eval/auc"]) if "eval/auc" in df else df.iloc[:0]
    paired = "eval/vs_script" in evals and evals["eval/vs_script"].notna().any()
    panels = 2 + bool(len(evals)) + bool(paired)
    fig, ax = plt.subplots(1, panels, figsize=(4.4 * panels, 3.2))
    train_rows = df.dropna(subset=["charts/success_rate"]) if "charts/success_rate" in df \
        else df.iloc[:0]
    ax[0].plot(train_rows["global_step"], train_rows["charts/success_rate"], color="tab:blue")
    ax[0].set(xlabel="policy steps", ylabel="success rate (training rows)", ylim=(0, 1))
    ax[1].plot(train_rows["global_step"], train_rows["charts/episodic_return"],
               color="tab:orange")
    ax[1].set(xlabel="policy steps", ylabel="episodic return")
    if len(evals):
        ax[2].errorbar(evals["global_step"], evals["eval/auc"], yerr=evals["eval/auc_se"],
                       color="tab:green", marker="o", capsize=3)
        ax[2].set(xlabel="policy steps", ylabel="M [%] (deterministic, +- SE)", ylim=(0, 100))
    if paired:
        rows = evals.dropna(subset=["eval/vs_script"])
        ax[3].axhline(0.0, color="grey", lw=1)
        ax[3].errorbar(rows["global_step"], rows["eval/vs_script"],
                       yerr=rows["eval/vs_script_se"].fillna(0.0), color="tab:purple",
                       marker="o", capsize=3)
        ax[3].set(xlabel="policy steps", ylabel="M - M(script) [points] (+- paired SE)")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    write_bytes_atomic(folder / "curve.png", buf.getvalue())
