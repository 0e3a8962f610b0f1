"""Training throughput of a design: policy steps/s of PPO's loop and of its rollout."""

from __future__ import annotations

from dataclasses import replace

from studio.design import HandDesign
from studio.errors import SimError
from studio.learn.budgets import BUDGETS
from studio.learn.ppo import PPOConfig, new_state, train
from studio.learn.ppo_defaults import default_ppo
from studio.learn.train_env import make_env
from studio.policies.residual import DEFAULT_BASE

__all__ = ["measure_throughput"]


def measure_throughput(design: HandDesign, budget: str = "standard", iterations: int = 2,
                       seed: int = 0) -> dict[str, float]:
    """Training throughput of a new residual training of `design` on `budget`'s rows: PPO run
    for `iterations` iterations after one warm-up iteration; policy steps/s of the whole loop
    (rollout, scripted base, observations, update) and of its rollout alone."""
    import time

    if budget not in BUDGETS:
        raise SimError(f"budget {budget!r} is unknown; allowed: {', '.join(BUDGETS)}")
    b = BUDGETS[budget]
    task, env = make_env(design, b.envs_per_instance, seed, DEFAULT_BASE)
    per_it = len(task.scene.names) * b.envs_per_instance * PPOConfig.rollout_steps
    config = replace(default_ppo(DEFAULT_BASE, task.layout), total_steps=per_it, seed=seed)
    state = new_state(task.layout.obs_dim, task.layout.act_dim, config)
    state = train(env, config, state)  # warm-up: thread pools, torch kernels, grasp trials
    t0 = time.perf_counter()
    state = train(env, replace(config, total_steps=per_it * (1 + iterations)), state)
    wall = time.perf_counter() - t0
    env.close()
    rollout = sum(per_it / m["charts/steps_per_s"] for m in state.curve[1:])
    return {"training_steps_per_s": round(per_it * iterations / wall, 1),
            "training_rollout_steps_per_s": round(per_it * iterations / rollout, 1),
            "training_rollout_share": round(rollout / wall, 3),
            "training_rows": float(len(task.scene.names) * b.envs_per_instance),
            "training_iterations": float(iterations)}
