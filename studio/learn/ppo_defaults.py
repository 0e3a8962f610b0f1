"""PPO settings a training starts from: a residual's start at its script, its warm-up."""

from __future__ import annotations

from typing import Any

from studio.learn.ppo import PPOConfig

__all__ = ["RESIDUAL_CRITIC_WARMUP", "RESIDUAL_MEAN_COEF", "default_ppo"]


RESIDUAL_MEAN_COEF = 0.0
"""`PPOConfig.mean_coef` of a residual by default: none. The pull made v3's residual inert
and stops the gains the gate would keep (measured: docs/policies.md#the-residual-recipe)."""
RESIDUAL_CRITIC_WARMUP = 30
"""Iterations a new residual trains its critic alone (`PPOConfig.critic_warmup`), at most a
tenth of the training: before the critic has learned, its advantages are noise
(docs/policies.md#the-residual-recipe)."""


def default_ppo(base: str, layout: Any, total_steps: int | None = None,
                rows: int | None = None, fine_tune: bool = False,
                noise: dict[str, float] | None = None) -> PPOConfig:
    """PPO settings of a training: a residual policy starts at its base exactly (zero actor
    output) with the residual's exploration noise per action block, its network's output in
    units of that noise (`ActorCritic`'s act_unit, log std 0), an L2 pull of the correction
    toward the script (RESIDUAL_MEAN_COEF) and, when new (not `fine_tune`) and `total_steps`
    and `rows` are given, a critic warm-up of RESIDUAL_CRITIC_WARMUP iterations (at most a
    tenth of them). `noise` replaces blocks of RESIDUAL_INIT_STD (`{"hand": 0.05}`)."""
    from studio.policies.residual import RESIDUAL_ACTOR_GAIN, RESIDUAL_INIT_STD, init_act_unit

    if base == "none":
        return PPOConfig()
    warmup = 0
    if total_steps is not None and rows and not fine_tune:
        iterations = total_steps // (rows * PPOConfig.rollout_steps)
        warmup = min(RESIDUAL_CRITIC_WARMUP, iterations // 10)
    std = {**RESIDUAL_INIT_STD, **(noise or {})}
    return PPOConfig(init_log_std=0.0, act_unit=init_act_unit(layout, std=std),
                     actor_gain=RESIDUAL_ACTOR_GAIN, mean_coef=RESIDUAL_MEAN_COEF,
                     critic_warmup=warmup)
