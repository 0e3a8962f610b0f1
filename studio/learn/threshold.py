"""Train a fresh policy until its M reaches a threshold (the transfer benchmark's scratch side)."""

from __future__ import annotations

from dataclasses import dataclass, replace

from studio.design import HandDesign
from studio.learn.budgets import BUDGETS
from studio.learn.ppo import TrainState, new_state, train
from studio.learn.ppo_defaults import default_ppo
from studio.learn.train_env import make_env
from studio.policies.residual import DEFAULT_BASE
from studio.progress import Progress, ProgressFn

__all__ = ["ThresholdResult", "train_to_threshold"]


@dataclass
class ThresholdResult:
    """What `train_to_threshold` measured."""

    reached: bool
    """Whether M reached q within the step limit."""
    steps: int
    """Training steps at the first evaluation with M >= q (else the steps trained)."""
    wall_s: float
    """Wall time, evaluations included [s]."""
    history: list[dict[str, float]]
    """Every evaluation: {"steps", "auc", "success_at_zero"}."""


def train_to_threshold(design: HandDesign, q: float, *, check_every: int = 72_000,
                       max_steps: int = 1_500_000, eval_goals: int = 4, seed: int = 0,
                       envs_per_instance: int | None = None, base: str = DEFAULT_BASE,
                       progress_fn: ProgressFn | None = None
                       ) -> ThresholdResult:
    """Train a fresh policy for `design` until its M reaches `q` [%] (the transfer benchmark's
    from-scratch side): PPO as in `train_design` with the `stone` budget's rows, scored by
    `studio.task.metric.evaluate(goals=eval_goals, seed=seed)` before training and every
    `check_every` steps, stopped at the first score >= q or after `max_steps`."""
    import time

    from studio.policies.checkpoint import PPOPolicy
    from studio.policies.residual import RESIDUAL_SCALE
    from studio.task.auc import passes_q
    from studio.task.metric import evaluate

    t0 = time.perf_counter()
    rows = envs_per_instance or BUDGETS["stone"].envs_per_instance
    task, env = make_env(design, rows, seed, base)
    config = replace(default_ppo(base, task.layout, max_steps, rows * len(task.scene.names)),
                     total_steps=max_steps, seed=seed)
    state = new_state(task.layout.obs_dim, task.layout.act_dim, config)
    doc = {"base": base, "residual_scale": dict(RESIDUAL_SCALE)}
    history: list[dict[str, float]] = []

    def score() -> bool:
        ev = evaluate(task, PPOPolicy(task.layout, state.model, doc, task),
                      goals=eval_goals, seed=seed)
        history.append({"steps": float(state.steps), "auc": float(ev.auc),
                        "success_at_zero": float(ev.success_at_zero)})
        if progress_fn is not None:
            progress_fn(Progress(state.steps, max_steps, "steps",
                                 {"threshold/auc": float(ev.auc),
                                  "threshold/success_at_zero": float(ev.success_at_zero)},
                                 f"M {ev.auc:.1f} % at {state.steps} steps (q {q:g} %)"))
        return passes_q(ev.auc, q)

    done = {"flag": score()}
    last = {"steps": 0}

    def on_iter(st: TrainState) -> None:
        if st.steps - last["steps"] >= check_every or st.steps >= max_steps:
            last["steps"] = st.steps
            done["flag"] = score()

    if not done["flag"]:
        state = train(env, config, state, on_iteration=on_iter, should_stop=lambda: done["flag"])
    env.close()
    return ThresholdResult(done["flag"], int(history[-1]["steps"]),
                           time.perf_counter() - t0, history)
