"""Branched evaluation: the steps before the force's onset run once per goal, then every force
level goes on from the same state, and each row ends exactly where it would have run alone."""

from __future__ import annotations

import numpy as np
import pytest

from studio.design import PRESETS
from studio.errors import SimError
from studio.policies.builtin import HoldStill, ScriptedPolicy
from studio.task.definition import TaskConfig
from studio.task.env import Task, TaskEnv
from studio.task.metric import evaluate
from studio.task.protocol import can_branch

INSTANCES = ["board_1", "pen_1", "sphere_0.75"]


class Unbranched:
    """The same policy without `branch`: every row runs from t = 0, none is dropped early."""

    def __init__(self, policy) -> None:
        self.policy = policy
        self.layout = getattr(policy, "layout", None)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self.policy.act(obs))


@pytest.fixture(scope="module")
def task() -> Task:
    return Task.for_design(PRESETS["v5"], objects=["board", "pen", "sphere"])


def _same(a, b) -> None:
    assert a.curves.equals(b.curves)
    assert a.per_instance_goal == b.per_instance_goal
    assert a.auc == b.auc and a.diverged == b.diverged and a.episodes == b.episodes


def test_force_free_steps_is_the_part_every_force_level_shares() -> None:
    config = TaskConfig()
    assert config.force_free_steps == 75  # onset 3 s at 0.04 s steps; 3.00 s gets 0.2
    assert config.force_factor(np.array([74]))[0] == 0.0
    assert config.force_factor(np.array([75]))[0] > 0.0
    assert TaskConfig(force_onset_s=0.0).force_free_steps == 0


def test_the_shipped_policies_can_branch_and_a_plain_one_cannot(task: Task) -> None:
    from studio.policies.experts import shipped
    from studio.policies.factory import make_policy

    assert can_branch(ScriptedPolicy(task)) and can_branch(HoldStill(task.hold_action()))
    assert can_branch(make_policy(str(shipped()["v5"]), task))
    assert not can_branch(Unbranched(ScriptedPolicy(task)))


@pytest.mark.sim
def test_branched_scripted_scores_equal_the_unbranched_bit_for_bit(task: Task) -> None:
    a = evaluate(task, ScriptedPolicy(task), goals=3, instances=INSTANCES, seed=4)
    b = evaluate(task, Unbranched(ScriptedPolicy(task)), goals=3, instances=INSTANCES, seed=4)
    _same(a, b)
    # Not a vacuous match: the force separates the levels (some held at 0 N, fewer at 1 N).
    curve = a.curve["success"].to_numpy()
    assert curve[0] > 0 and curve[-1] < curve[0]


@pytest.mark.sim
def test_branched_expert_scores_equal_the_unbranched_in_small_batches(task: Task) -> None:
    from studio.policies.experts import shipped
    from studio.policies.factory import make_policy

    ref = str(shipped()["v5"])
    # max_batch 22: a few goals per batch, so a sweep spans several batches.
    a = evaluate(task, make_policy(ref, task), goals=3, instances=INSTANCES, max_batch=22)
    b = evaluate(task, Unbranched(make_policy(ref, task)), goals=3, instances=INSTANCES)
    _same(a, b)


@pytest.mark.parametrize("level", ["poses", "place"])
@pytest.mark.sim
def test_branched_scores_equal_the_unbranched_at_the_poses_and_place_levels(level: str) -> None:
    from studio.policies.place import task_for

    task = task_for(PRESETS["v5"], TaskConfig(level=level), objects=["pen", "ring"],
                    scales=[1.0])
    assert task.config.force_free_steps > 0
    a = evaluate(task, ScriptedPolicy(task), goals=2, seed=1)
    b = evaluate(task, Unbranched(ScriptedPolicy(task)), goals=2, seed=1)
    _same(a, b)
    assert a.per_pose == b.per_pose


def test_continue_from_refuses_rows_of_other_episodes(task: Task) -> None:
    inst = np.zeros(2, dtype=int)
    with TaskEnv(task, inst, 0.0, seed=0, auto_reset=False) as pre, \
            TaskEnv(task, inst, 0.5, seed=1, auto_reset=False) as other_seed, \
            TaskEnv(task, inst, 0.5, seed=0, auto_reset=False) as env:
        with pytest.raises(SimError, match="ran other episodes"):
            other_seed.continue_from(pre, np.array([0, 1]))
        with pytest.raises(SimError, match="source rows in 0..1"):
            env.continue_from(pre, np.array([0, 2]))
        for _ in range(task.config.force_free_steps + 1):
            pre.step(np.zeros((2, task.layout.act_dim)))
        with pytest.raises(SimError, match="past the 75 before the force"):
            env.continue_from(pre, np.array([0, 1]))


def test_scripted_memory_follows_its_rows(task: Task) -> None:
    pol = ScriptedPolicy(task)
    with TaskEnv(task, np.array([0, 1]), 0.0, keys=np.array([3, 4]), auto_reset=False) as env:
        pol.act(env.observe())
    xy, rows = pol._xy.copy(), pol._rows.copy()
    pol.branch(np.array([1, 1, 0]))
    np.testing.assert_array_equal(pol._xy, xy[[1, 1, 0]])
    np.testing.assert_array_equal(pol._rows, rows[[1, 1, 0]])
