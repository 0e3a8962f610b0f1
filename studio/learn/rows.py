"""Env rows of a training: more where its script fails, where its gate is on, per cell."""

from __future__ import annotations

from typing import Any

import numpy as np

from studio.errors import SimError

__all__ = ["FOCUS_CELL_GOALS", "FOCUS_FLOOR", "FOCUS_GOALS", "FOCUS_SEED", "cell_rows",
           "focus_rows", "gate_rows"]


FOCUS_SEED = 2003
"""Episode seed of the script's pre-evaluation that `focus` allocates rows by (no report or
gate uses it)."""
FOCUS_GOALS = 2
"""Goals per instance and force level of that pre-evaluation (18 x 11 x 2 = 396 episodes)."""
FOCUS_CELL_GOALS = 8
"""Goals of that pre-evaluation at level `poses`, where rows go to cells (instance and goal
pose): 2 per pose (18 x 11 x 8 = 1,584 episodes)."""
FOCUS_FLOOR = 0.25
"""Row weight of an instance its script always solves; one it never solves weighs
FOCUS_FLOOR + 1 (5x). Every instance keeps rows, so the policy still sees all of them."""


def focus_rows(per_instance: dict[str, float], envs_per_instance: int,
               total: int | None = None) -> list[int]:
    """Env rows per instance, in `per_instance`'s order, for a residual training that spends
    its samples where its script fails: weight FOCUS_FLOOR + (1 - M_i / 100) from the
    script's M_i [%], the same total as `envs_per_instance` rows each (or `total`), at
    least 1 each. At level `poses` the keys are cells (instance and goal pose)."""
    m = np.array([float(v) for v in per_instance.values()])
    total = envs_per_instance * len(m) if total is None else int(total)
    w = FOCUS_FLOOR + 1.0 - np.clip(m, 0.0, 100.0) / 100.0
    rows = np.maximum(1, np.floor(total * w / w.sum())).astype(int)
    order = np.argsort(-(total * w / w.sum() - rows))  # largest remainders first
    for k in range(total - int(rows.sum())):
        rows[order[k % len(rows)]] += 1
    return [int(r) for r in rows]


def gate_rows(names: list[str], on: list[str], envs_per_instance: int) -> list[int]:
    """Env rows per instance, in `names`' order, for fine-tuning a gated residual where its
    gate has the correction on: one row on each other instance (it plays its script there,
    so what it learns there is thrown away), the rest of `envs_per_instance` rows each shared
    evenly by the `on` instances (largest first on a remainder: the earliest)."""
    total, keep = envs_per_instance * len(names), [n in set(on) for n in names]
    if not any(keep):
        raise SimError("the gate has the correction on nowhere: fine-tuning cannot change what "
                       "the policy plays")
    off = len(names) - sum(keep)
    share, extra = divmod(total - off, sum(keep))
    rows, k = [], 0
    for on_here in keep:
        rows.append(share + (1 if k < extra else 0) if on_here else 1)
        k += on_here
    return rows


def cell_rows(task: Any, rows_per_cell: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """Env rows of a training focused per cell (level `poses`): (scene instance index, goal
    pose index) per row, from {`instance/pose`: rows} (`cell_goal_scores`' cells). A cell
    that stands for several poses (cross3d's axis-aligned three, the sphere's four) cycles
    its rows through them, so every pose keeps its goal position."""
    from studio.task.poses import POSES, pose_classes

    instance: list[int] = []
    poses: list[int] = []
    for cell, n in rows_per_cell.items():
        name, _, pose = cell.partition("/")
        if name not in task.scene.names or pose not in POSES or int(n) < 1:
            raise SimError(f"focus cell {cell!r} with {n!r} rows: need INSTANCE/POSE of this "
                           f"task ({', '.join(POSES)}) and at least 1 row")
        k = task.scene.index(name)
        classes = pose_classes(task.pose_quat[k])
        members = [p for p in range(len(POSES)) if classes[p] == POSES.index(pose)]
        if not members:
            raise SimError(f"focus cell {cell!r}: {pose!r} is not a pose its goal tells apart")
        instance += [k] * int(n)
        poses += [members[j % len(members)] for j in range(int(n))]
    return np.array(instance, dtype=int), np.array(poses, dtype=int)
