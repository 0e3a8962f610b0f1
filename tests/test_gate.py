"""The gate of a residual policy: the correction acts only where validation says it helps."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from studio.design import PRESETS
from studio.errors import SimError


@pytest.fixture(scope="module")
def pen_task():
    from studio.task.env import Task

    return Task.for_design(PRESETS["v5"], objects=["pen", "ring"], scales=[1.0])


def _bias_model(task, hand_bias: float, hidden=(16,)):
    """A residual network whose correction is a constant `hand_bias` on every hand action."""
    from studio.policies.networks import ActorCritic

    model = ActorCritic(task.layout.obs_dim, task.layout.act_dim, hidden)
    nm = dict(task.layout.act)["mount"]
    with torch.no_grad():
        model.actor[-1].weight.zero_()
        model.actor[-1].bias.zero_()
        model.actor[-1].bias[nm:] = hand_bias
    return model


def _save(tmp_path, task, model, name="r.pt", **extra):
    from studio.policies.checkpoint import save_ppo_policy

    return save_ppo_policy(tmp_path / name, model, task.layout.to_json(), base="scripted",
                           **extra)


def test_a_gated_off_instance_runs_its_base_and_a_gated_on_one_the_correction(
        tmp_path, pen_task):
    from studio.policies.builtin import ScriptedPolicy
    from studio.policies.checkpoint import load_policy
    from studio.policies.residual import scale_vector
    from studio.task.env import TaskEnv

    path = _save(tmp_path, pen_task, _bias_model(pen_task, -0.5),
                 gate={"on": ["pen_1"], "seed": 5})
    policy = load_policy(path, pen_task)
    assert policy.gate["on"] == ["pen_1"]
    script = ScriptedPolicy(pen_task)
    with TaskEnv(pen_task, np.array([0, 1, 0, 1]), seed=2) as env:
        obs = env.reset()
        onehot = obs[:, pen_task.layout.obs_slice("object_id")].argmax(axis=1)
        assert [pen_task.layout.objects[i] for i in onehot] == ["pen_1", "ring_1"] * 2
        base = script.act(obs)
        diff = policy.act(obs) - base
    nm = dict(pen_task.layout.act)["mount"]
    corr = scale_vector(pen_task.layout) * np.r_[np.zeros(nm), np.full(diff.shape[1] - nm, -0.5)]
    full = np.clip(base + corr, -1, 1) - base  # the whole correction, as clipping leaves it
    assert np.count_nonzero(full[[0, 2]]) > 4
    assert np.all(diff[[1, 3]] == 0.0)  # ring_1: the script alone
    assert diff[[0, 2]] == pytest.approx(full[[0, 2]], abs=1e-6)  # pen_1: the correction
    # Without a gate the correction acts everywhere.
    ungated = load_policy(_save(tmp_path, pen_task, _bias_model(pen_task, -0.5), "u.pt"),
                          pen_task)
    assert ungated.gate is None
    assert ungated.act(obs) - base == pytest.approx(full, abs=1e-6)


def test_a_gate_naming_an_unknown_instance_is_refused(tmp_path, pen_task):
    from studio.policies.checkpoint import load_policy

    path = _save(tmp_path, pen_task, _bias_model(pen_task, 0.0), gate={"on": ["cube_1"]})
    with pytest.raises(SimError, match="gate names instance .cube_1., which its layout does not have; instances: barbell_0.75"):
        load_policy(path, pen_task)
    path = _save(tmp_path, pen_task, _bias_model(pen_task, 0.0), "b.pt", gate={"on": "pen_1"})
    with pytest.raises(SimError, match="must list instance names under 'on'"):
        load_policy(path, pen_task)


def test_the_rule_keeps_a_gain_beyond_its_margin_and_refuses_losses_and_noise():
    from studio.learn.gate import decide

    base = {"a": [50, 50, 50, 50], "b": [100, 100, 100, 100], "c": [0, 100, 0, 100],
            "d": [20, 20, 20, 20]}
    residual = {"a": [100, 90, 100, 80],   # +42.5, small spread: on
                "b": [0, 100, 0, 100],     # a loss: off
                "c": [100, 0, 100, 100],   # +25 but SE 47.9: inside the noise, off
                "d": [20, 20, 20, 20]}     # no change: off
    on, rows = decide(residual, base, margin_se=2.0)
    assert on == ["a"]
    assert rows["a"]["diff"] == pytest.approx(42.5)
    assert rows["c"]["diff"] == pytest.approx(25.0) and rows["c"]["diff_se"] == pytest.approx(47.8714, abs=1e-3)
    assert decide(residual, base, margin_se=0.5)[0] == ["a", "c"]


def test_select_gate_refuses_a_harmful_correction_and_writes_the_record(tmp_path, pen_task):
    from studio.learn.gate import gate_policy, select_gate
    from studio.policies.checkpoint import load_checkpoint, load_policy

    # A hand fully opened by the correction drops every object: the gate must stay off.
    path = _save(tmp_path, pen_task, _bias_model(pen_task, -1.0))
    gate = select_gate(pen_task, path, goals=2, seed=3, forces=[0.0, 1.0])
    assert gate["on"] == [] and gate["seed"] == 3 and gate["goals"] == 2
    assert set(gate["per_instance"]) == {"pen_1", "ring_1"}
    assert gate["auc_base"] > gate["auc_residual"]
    for row in gate["per_instance"].values():
        assert row["diff"] == pytest.approx(row["residual"] - row["base"], abs=1e-3)
    before = load_checkpoint(path)[1]["state_dict"]
    gate_policy(path, gate)
    doc = load_checkpoint(path)[1]
    assert doc["gate"]["on"] == []
    assert all(torch.equal(before[k], doc["state_dict"][k]) for k in before)
    assert load_policy(path, pen_task).gate["seed"] == 3
    # A policy without a base has nothing to gate.
    from studio.policies.checkpoint import save_ppo_policy

    plain = save_ppo_policy(tmp_path / "plain.pt", _bias_model(pen_task, 0.0),
                            pen_task.layout.to_json())
    with pytest.raises(SimError, match="is not a residual policy"):
        select_gate(pen_task, plain, goals=2, forces=[0.0, 1.0])
    with pytest.raises(SimError, match="gate goals = 1; must be an integer >= 2"):
        select_gate(pen_task, path, goals=1)


def test_evaluation_scores_each_instance_at_each_goal(pen_task):
    from studio.policies.builtin import ScriptedPolicy
    from studio.task.metric import evaluate

    ev = evaluate(pen_task, ScriptedPolicy(pen_task), forces=[0.0, 0.5, 1.0], goals=3, seed=4)
    assert list(ev.per_instance_goal) == list(ev.per_instance)
    table = np.array(list(ev.per_instance_goal.values()))  # [I, G]
    assert table.shape == (2, 3)
    assert table.mean(axis=0) == pytest.approx(ev.per_goal)
    assert table.mean(axis=1) == pytest.approx(list(ev.per_instance.values()))


def test_studio_gate_prints_its_record_and_evaluate_warns_at_the_gate_seed(tmp_path, cli):
    from studio.task.env import Task

    task = Task.for_design(PRESETS["v5"])
    path = _save(tmp_path, task, _bias_model(task, -1.0))
    r = cli("gate", "--design", "v5", "--policy", str(path), "--goals", "2", "--seed", "11",
            "--out", str(tmp_path / "g.pt"), "--json", "--no-progress")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["on"] == [] and len(doc["per_instance"]) == 18 and doc["seed"] == 11
    r = cli("evaluate", "--design", "v5", "--policy", str(tmp_path / "g.pt"), "--goals", "1",
            "--object", "pen", "--scale", "1", "--forces", "2", "--seed", "11", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "gate was chosen on the episodes of seed 11" in r.stderr
    r = cli("gate", "--design", "v5", "--policy", str(tmp_path / "missing.pt"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "does not exist" in r.stderr


@pytest.mark.sim
def test_at_level_poses_the_gate_decides_per_cell(tmp_path):
    """At level poses the unit is an instance and a goal pose: a correction that wins on one
    pose of an instance and loses on another is kept where it wins, which a gate per instance
    would refuse; the record lists cells and the policy reads them."""
    from studio.learn.gate import decide, gate_policy, select_gate
    from studio.policies.checkpoint import load_policy
    from studio.task.definition import TaskConfig
    from studio.task.env import Task
    from studio.task.metric import cell_goal_scores, episode_key
    from studio.task.poses import episode_pose

    task = Task.for_design(PRESETS["v5"], TaskConfig(level="poses"), objects=["pen", "ring"],
                           scales=[1.0])
    onehot = int(task.onehot_index[task.scene.index("pen_1")])
    pose = [episode_pose(int(episode_key(onehot, g)), 0) for g in range(16)]
    base = {"pen_1": [50.0] * 16, "ring_1": [50.0] * 16}
    # pen_1: +20 at vertical (3), -30 at tilt45 (1), the same elsewhere; ring_1 unchanged.
    res = {"pen_1": [50.0 + {3: 20.0 + g % 2, 1: -30.0}.get(p, 0.0)
                     for g, p in enumerate(pose)], "ring_1": [50.0] * 16}
    assert decide(res, base)[0] == []  # per instance: the loss cancels the gain
    on, _ = decide(cell_goal_scores(task, res), cell_goal_scores(task, base))
    assert on == ["pen_1/vertical"]
    path = _save(tmp_path, task, _bias_model(task, -1.0))
    gate = select_gate(task, path, goals=4, seed=3, forces=[0.0, 1.0])
    assert gate["on"] == [] and gate["goals"] == 4 and "per_instance" not in gate
    assert set(gate["per_cell"]) == {f"{n}_1/{p}" for n in ("pen", "ring")
                                     for p in ("horizontal", "tilt45", "cigarette", "vertical")}
    gate_policy(path, {**gate, "on": ["pen_1/vertical"]})
    assert load_policy(path, task).residual.gate.shape == (len(task.objects), 4)
