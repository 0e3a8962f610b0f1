"""What benchmark v2 made the benchmark measure, still true under v3: the thumb matters,
every object counts, infeasible designs are refused (docs/task-and-metric.md). Scripted grasps on real rollouts; slow-marked where a
test runs more than a few hundred episodes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from studio.design import PRESETS
from studio.policies.factory import make_policy
from studio.task.definition import TaskConfig
from studio.task.env import Task
from studio.task.metric import evaluate, paired_difference

THUMB_OBJECTS = ("sphere", "board", "ring", "cross3d")


def _s0(design, objects, config=None, goals=4, seed=0) -> float:
    task = Task.for_design(design, config, objects=list(objects))
    ev = evaluate(task, make_policy("scripted", task), forces=[0.0, 1.0], goals=goals,
                  seed=seed)
    return float(ev.curves[ev.curves.force == 0.0]["success"].mean())


@pytest.mark.slow
def test_switching_the_thumb_off_costs_grasps():
    """Scripted v5: the thumb's ablation lowers S(0) by at least 30 points over the sphere,
    board, ring and cross3d instances (the grasps oppose the thumb)."""
    with_thumb = _s0(PRESETS["v5"], THUMB_OBJECTS)
    without = _s0(PRESETS["v5"], THUMB_OBJECTS, TaskConfig(ablate=("thumb",)))
    assert with_thumb - without >= 0.30, (with_thumb, without)


@pytest.mark.slow
def test_where_the_thumb_sits_changes_the_score_beyond_the_noise():
    """v5 with its thumb moved to the bottom middle of the palm (where v6 and v7 have theirs)
    scores differently from v5 by more than 3 paired standard errors, on the same episodes
    (benchmark v3's range, coarsely: 0, 10, 20, 30 N; measured +9.3 +- 1.6 at 8 goals; the
    corner (-20, 40, -45) that cost 16 points under v2's goal region is +2.0 +- 1.6 now)."""
    v5 = PRESETS["v5"]
    middle = dataclasses.replace(v5, thumb_x=0.0, thumb_yaw=0.0, name="middle")

    def ev(design):
        task = Task.for_design(design)
        return evaluate(task, make_policy("scripted", task), forces=[0.0, 10.0, 20.0, 30.0],
                        goals=8, seed=0)

    d = paired_difference(ev(v5), ev(middle))
    assert abs(d["diff"]) > 3 * d["diff_se"], d


@pytest.mark.slow
def test_every_object_counts_for_some_preset():
    """Each of the six objects reaches S(0) >= 0.5 under the scripted grasp of at least one
    preset (no object scores nothing for every design)."""
    best = {}
    for name in ("v3", "v5", "v6", "v7"):
        task = Task.for_design(PRESETS[name])
        ev = evaluate(task, make_policy("scripted", task), forces=[0.0, 1.0], goals=4, seed=0)
        at0 = ev.curves[ev.curves.force == 0.0].groupby("object")["success"].mean()
        for obj, s0 in at0.items():
            best[obj] = max(best.get(obj, 0.0), float(s0))
    assert set(best) == {"barbell", "board", "cross3d", "pen", "ring", "sphere"}
    assert all(v >= 0.5 for v in best.values()), best


def test_the_goal_region_is_the_same_for_every_design():
    a = Task.for_design(PRESETS["v5"], objects=["sphere"])
    b = Task.for_design(PRESETS["v7"], objects=["sphere"])
    np.testing.assert_array_equal(a.goal_center, b.goal_center)
