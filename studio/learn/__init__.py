"""Learning: PPO over the batched task and the trainer (budgets, checkpoints, resume)."""

from __future__ import annotations

from studio.lazy import lazy_getattr

__all__ = ["BUDGETS", "PPOConfig", "train", "train_design", "train_to_threshold"]

_LAZY = {
    "PPOConfig": "studio.learn.ppo",
    "train": "studio.learn.ppo",
    "BUDGETS": "studio.learn.budgets",
    "train_design": "studio.learn.trainer",
    "train_to_threshold": "studio.learn.threshold",
}


__getattr__ = lazy_getattr(__name__, _LAZY)
