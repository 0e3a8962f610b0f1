"""The env a training runs on: a TaskEnv over its rows, wrapped as a residual of its base."""

from __future__ import annotations

from typing import Any

import numpy as np

from studio.design import HandDesign
from studio.errors import SimError
from studio.learn.rows import cell_rows

__all__ = ["make_env"]


def make_env(design: HandDesign, envs_per_instance: int, seed: int, base: str = "none",
              task_config: Any = None, residual_scale: dict[str, float] | None = None,
              rows_per_instance: list[int] | None = None, task: Any = None,
              grasp_choice: dict[str, Any] | None = None,
              rows_per_cell: dict[str, int] | None = None):
    """The task and the env PPO trains on: a TaskEnv, wrapped as a ResidualEnv for a base.
    `rows_per_instance` (one count per instance) replaces `envs_per_instance` rows each;
    `rows_per_cell` (level `poses`: {`instance/pose`: rows}, `cell_rows`) fixes each row's
    goal pose as well; `task`, if given, is `design`'s task at `task_config` already built
    (not built again); `grasp_choice` (a `studio.learn.grasp_choice` record) sets the base
    script's grasps."""
    from studio.policies.place import task_for
    from studio.policies.residual import ResidualEnv, base_policy, scale_vector
    from studio.task.env import TaskEnv

    if task is None:
        task = task_for(design, task_config)
    n_inst = len(task.scene.names)
    row_pose = None
    if rows_per_cell is not None:
        instance, row_pose = cell_rows(task, rows_per_cell)
        rows = len(instance)
    elif rows_per_instance is None:
        rows = n_inst * envs_per_instance
        instance = np.arange(rows) % n_inst
    else:
        if len(rows_per_instance) != n_inst or min(rows_per_instance) < 1:
            raise SimError(f"rows_per_instance needs {n_inst} counts of at least 1, got "
                           f"{rows_per_instance!r}")
        instance = np.repeat(np.arange(n_inst), rows_per_instance)
        rows = len(instance)
    # Constant forces spread evenly over the range the metric scores, [0, force_max] N
    # (random direction per episode).
    force = np.linspace(0.0, task.config.force_max, rows)[
        np.random.default_rng(seed).permutation(rows)]
    env: Any = TaskEnv(task, instance, force, seed=seed, poses=row_pose)
    if base != "none":
        env = ResidualEnv(env, base_policy(base, task, grasp_choice),
                          scale_vector(task.layout, residual_scale))
    return task, env

