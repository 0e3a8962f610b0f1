"""The benchmark task: batched episodes, observation/action spaces, and the robustness metric.

The light names (config, spaces, AUC maths) import eagerly; the ones that need MuJoCo or
pandas load on first access, so `import studio.task` stays fast.
"""

from __future__ import annotations

from studio.lazy import lazy_getattr
from studio.task.auc import F_MAX, auc, check_force_grid, force_grid
from studio.task.definition import TaskConfig
from studio.task.protocol import Policy, layout_of
from studio.task.spaces import LEVELS, TaskLayout, check_layout

__all__ = [
    "DEFAULT_GOALS",
    "F_MAX",
    "LEVELS",
    "BatchedSim",
    "Evaluation",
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
    "layout_of",
]

_LAZY = {
    "BatchedSim": "studio.task.backend",
    "DEFAULT_GOALS": "studio.task.metric",
    "Evaluation": "studio.task.metric",
    "evaluate": "studio.task.metric",
    "Task": "studio.task.env",
    "TaskEnv": "studio.task.env",
}


__getattr__ = lazy_getattr(__name__, _LAZY)
