"""Grasp choice from episodes: the rule, the script that plays it, and the policies that carry it."""

from __future__ import annotations

import numpy as np
import pytest

from studio.design import PRESETS
from studio.errors import SimError


@pytest.fixture(scope="module")
def pen_task():
    from studio.task.env import Task

    return Task.for_design(PRESETS["v5"], objects=["pen", "ring"], scales=[1.0])


def test_the_rule_takes_a_gain_beyond_its_margin_and_keeps_the_planner_elsewhere():
    from studio.learn.grasp_choice import choose_cells

    planner = {"a": [0.0] * 8, "b": [50.0] * 8, "c": [10.0, 30.0] * 4}
    cands = {"a": {"wrap": [0.0, 25.0] * 4, "pinch": [0.0] * 8},  # +12.5 +- 4.7: taken
             "b": {"wrap": [40.0] * 8},  # a loss: refused
             "c": {"wrap": [30.0, 10.0] * 4}}  # no gain on average: refused
    choice, rows = choose_cells(planner, cands, margin_se=2.0)
    assert choice == {"a": "wrap"}
    assert rows["a"]["best"] == "wrap" and rows["a"]["diff"] == pytest.approx(12.5)
    assert rows["a"]["diff_se"] == pytest.approx(12.5 / np.sqrt(7), abs=1e-4)  # sd / sqrt(n)
    assert rows["b"]["diff"] == pytest.approx(-10.0) and "b" not in choice
    # A margin wider than the gain refuses it too.
    assert choose_cells(planner, cands, margin_se=3.0)[0] == {}


@pytest.mark.sim
def test_a_chosen_grasp_replaces_the_planners_pick_on_its_instance_only():
    from studio.model.grasp_plan import candidate_grasps, pose_candidates
    from studio.model.objects import INSTANCES
    from studio.policies.scripted import ScriptedGrasp

    design = PRESETS["v3"]
    keys = [i.key for i in INSTANCES]
    k = keys.index("ring_1.25")
    label = candidate_grasps(design, INSTANCES[k])[1].label
    planner = ScriptedGrasp.plan(design)
    chosen = ScriptedGrasp.plan(design, chosen={"ring_1.25": label})
    assert [chosen.poses[r].label for r in chosen.rows_of[k]] == [label]
    assert planner.poses[planner.default[k]].label != label
    for j in range(len(keys)):  # every other instance keeps the planner's table
        if j != k:
            assert [chosen.poses[r].label for r in chosen.rows_of[j]] == \
                [planner.poses[r].label for r in planner.rows_of[j]]
    # Level poses: a cell is an instance and a goal pose.
    p = keys.index("pen_1")
    cand = pose_candidates(design, INSTANCES[p])[-1].label
    poses = ScriptedGrasp.plan(design, level="poses", chosen={"pen_1/vertical": cand})
    assert poses.poses[poses.pose_rows[p][3]].label == cand
    with pytest.raises(SimError, match="'grip' is not one of its candidate grasps; allowed: "
                                       "scissor, wrap"):
        ScriptedGrasp.plan(design, chosen={"ring_1.25": "grip"})
    with pytest.raises(SimError, match="grasp choice names 'ring_2'; at level 'grasp' it maps "
                                       "instance names"):
        ScriptedGrasp.plan(design, chosen={"ring_2": label})
    with pytest.raises(SimError, match="maps instance/pose names"):
        ScriptedGrasp.plan(design, level="poses", chosen={"pen_1": cand})


@pytest.mark.sim
def test_select_grasps_records_every_cell_and_a_policy_carries_its_choice(pen_task, tmp_path):
    from studio.learn.gate import select_gate
    from studio.learn.grasp_choice import CHOICE_SEED, select_grasps
    from studio.policies.checkpoint import load_policy, save_ppo_policy
    from studio.policies.networks import ActorCritic
    from studio.task.definition import TaskConfig

    record = select_grasps(pen_task, goals=2, forces=[0.0, 1.0], margin_se=0.0)
    assert set(record["per_cell"]) == {"pen_1", "ring_1"}
    assert record["seed"] == CHOICE_SEED and record["level"] == "grasp"
    assert record["metric_version"] == TaskConfig().metric_version
    assert set(record["choice"]) <= set(record["per_cell"])
    assert record["auc_chosen"] >= record["auc_planner"]
    # A residual whose record chooses ring_1's wrap plays it in its base, and its gate
    # validates against that base.
    from studio.model.grasp_plan import candidate_grasps
    from studio.model.objects import INSTANCES

    ring = next(i for i in INSTANCES if i.key == "ring_1")
    wrap = candidate_grasps(PRESETS["v5"], ring)[1].label
    model = ActorCritic(pen_task.layout.obs_dim, pen_task.layout.act_dim, (16,), actor_gain=0.0)
    path = save_ppo_policy(tmp_path / "r.pt", model, pen_task.layout.to_json(), base="scripted",
                           grasp_choice={**record, "choice": {"ring_1": wrap}})
    policy = load_policy(path, pen_task)
    script = policy.residual.base.script
    k = [i.key for i in INSTANCES].index("ring_1")
    assert [script.poses[r].label for r in script.rows_of[k]] == [wrap]
    gate = select_gate(pen_task, path, goals=2, seed=3, forces=[0.0, 1.0])
    assert gate["per_instance"]["ring_1"]["diff"] == 0.0  # a zero correction = its base


def test_train_refuses_a_grasp_choice_for_a_fine_tuning(cli, tmp_path):
    r = cli("train", "--design", "v5", "--out", str(tmp_path / "x.pt"), "--budget", "tiny",
            "--init", str(tmp_path / "none.pt"), "--choose-grasps")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "--choose-grasps is for a new residual: a fine-tuning (--init) keeps" in r.stderr
