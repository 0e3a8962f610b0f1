"""Training budgets by name: env rows per object instance and policy steps (the CLI's and the
UI's choices)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BUDGETS", "Budget"]


@dataclass(frozen=True)
class Budget:
    """How much to train: env rows, PPO steps, checkpoint spacing."""

    envs_per_instance: int
    """Parallel env rows per object instance (18 instances)."""
    total_steps: int
    """Policy steps to train for."""
    checkpoint_every: int = 10
    """Iterations between checkpoints."""
    eval_every: int = 0
    """Policy steps between evaluations of M for the learning curve (0: none)."""
    eval_goals: int = 4
    """Goals per instance and force of those evaluations (`studio.task.metric.evaluate`, at
    one seed, so successive points are paired)."""


BUDGETS: dict[str, Budget] = {
    "tiny": Budget(envs_per_instance=2, total_steps=18 * 2 * 50 * 3, checkpoint_every=1),
    "stone": Budget(envs_per_instance=8, total_steps=300_000),
    "quick": Budget(envs_per_instance=8, total_steps=1_500_000, eval_every=300_000),
    "standard": Budget(envs_per_instance=14, total_steps=6_000_000, eval_every=750_000),
}
