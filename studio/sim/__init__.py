"""Batched benchmark task, policies and the AUC robustness metric (DESIGN.md section 3).

The light names (config, layout, AUC maths) import eagerly; the ones that need MuJoCo,
pandas or torch load on first access, so `import studio.sim` stays fast.
"""

from __future__ import annotations

import importlib
from typing import Any

from studio.sim.auc import F_MAX, auc, check_force_grid, force_grid
from studio.sim.layout import ACTION_MODES, LEVELS, TaskLayout, check_layout
from studio.sim.task import TaskConfig

__all__ = [
    "ACTION_MODES",
    "DEFAULT_GOALS",
    "F_MAX",
    "LEVELS",
    "BatchedSim",
    "Evaluation",
    "HoldStill",
    "MLPPolicy",
    "Policy",
    "Task",
    "TaskConfig",
    "TaskEnv",
    "TaskLayout",
    "auc",
    "check_force_grid",
    "check_layout",
    "evaluate",
    "force_grid",
    "load_policy",
    "make_policy",
]

_LAZY = {
    "BatchedSim": "studio.sim.backend",
    "DEFAULT_GOALS": "studio.sim.metric",
    "Evaluation": "studio.sim.metric",
    "evaluate": "studio.sim.metric",
    "HoldStill": "studio.sim.policy",
    "Policy": "studio.sim.policy",
    "make_policy": "studio.sim.policy",
    "MLPPolicy": "studio.sim.checkpoint",
    "load_policy": "studio.sim.checkpoint",
    "Task": "studio.sim.env",
    "TaskEnv": "studio.sim.env",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'studio.sim' has no attribute {name!r}")
