"""Learning: PPO over the batched task and the trainer (budgets, checkpoints, resume)."""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["BUDGETS", "PPOConfig", "train", "train_design", "train_to_threshold"]

_LAZY = {
    "PPOConfig": "studio.learn.ppo",
    "train": "studio.learn.ppo",
    "BUDGETS": "studio.learn.budgets",
    "train_design": "studio.learn.trainer",
    "train_to_threshold": "studio.learn.trainer",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'studio.learn' has no attribute {name!r}")
