"""Residual policies: zero residual is the script, checkpoints carry their base, errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from studio.design import PRESETS
from studio.errors import SimError


@pytest.fixture(scope="module")
def pen_task():
    from studio.task.env import Task

    return Task.for_design(PRESETS["v5"], objects=["pen", "ring"], scales=[1.0])


def _zero_model(task, hidden=(16,)):
    from studio.policies.networks import ActorCritic

    model = ActorCritic(task.layout.obs_dim, task.layout.act_dim, hidden)
    with torch.no_grad():
        model.actor[-1].weight.zero_()
        model.actor[-1].bias.zero_()
    return model


def test_scale_vector_follows_the_action_blocks(pen_task):
    from studio.policies.residual import RESIDUAL_SCALE, scale_vector

    s = scale_vector(pen_task.layout)
    nm = dict(pen_task.layout.act)["mount"]
    assert s.shape == (pen_task.layout.act_dim,)
    assert np.all(s[:nm] == RESIDUAL_SCALE["mount"]) and np.all(s[nm:] == RESIDUAL_SCALE["hand"])
    with pytest.raises(SimError, match="no entry for action block 'hand'"):
        scale_vector(pen_task.layout, {"mount": 1.0})


def test_a_zero_residual_acts_as_the_script_and_a_bias_shifts_it(pen_task):
    from studio.policies.builtin import ScriptedPolicy
    from studio.policies.residual import ResidualPolicy, scale_vector
    from studio.task.env import TaskEnv

    env = TaskEnv(pen_task, np.array([0, 1, 0, 1]), force=0.3, seed=2)
    obs = env.reset()
    script, model = ScriptedPolicy(pen_task), _zero_model(pen_task)
    residual = ResidualPolicy(ScriptedPolicy(pen_task), model, scale_vector(pen_task.layout))
    for _ in range(20):
        a = script.act(obs)
        assert residual.act(obs) == pytest.approx(a, abs=1e-7)
        obs = env.step(a).obs
    with torch.no_grad():
        model.actor[-1].bias.fill_(0.5)
    shifted = residual.act(obs) - script.act(obs)
    scale = scale_vector(pen_task.layout)
    room = np.clip(script.act(obs) + 0.5 * scale, -1, 1) - script.act(obs)
    assert shifted == pytest.approx(room, abs=1e-6)
    env.close()


def test_residual_checkpoint_needs_its_task_and_keeps_its_base(tmp_path, pen_task):
    from studio.policies.checkpoint import load_policy, load_ppo_model, save_ppo_policy

    model = _zero_model(pen_task)
    save_ppo_policy(tmp_path / "r.pt", model, pen_task.layout.to_json(), base="scripted",
                    residual_scale={"mount": 0.25, "hand": 0.1})
    policy = load_policy(tmp_path / "r.pt", pen_task)
    assert policy.base == "scripted"
    with pytest.raises(SimError, match="base 'scripted' needs the task"):
        load_policy(tmp_path / "r.pt", pen_task.layout)
    with pytest.raises(SimError, match="residual of base 'scripted'; this training uses base "
                                       "'none'"):
        load_ppo_model(tmp_path / "r.pt", pen_task.layout, "none")
    save_ppo_policy(tmp_path / "bad.pt", model, pen_task.layout.to_json(), base="magic")
    with pytest.raises(SimError, match="base 'magic' is unknown; allowed: none, scripted"):
        load_policy(tmp_path / "bad.pt", pen_task)


@pytest.mark.sim
def test_training_a_residual_writes_its_base_and_fine_tuning_keeps_it(tmp_path):
    from studio.learn.trainer import train_design
    from studio.policies.residual import RESIDUAL_SCALE

    first = train_design(PRESETS["v5"], tmp_path / "a.pt", "tiny")
    doc = torch.load(first.policy_path, weights_only=True)
    assert doc["base"] == "scripted" and doc["residual_scale"] == RESIDUAL_SCALE
    # The residual starts from the script: its first finished episodes already lift objects.
    rates = [m["charts/success_rate"] for m in first.curve]
    assert next(r for r in rates if np.isfinite(r)) > 0.0, rates
    # Fine-tuning asks for base none but inherits scripted from its init.
    second = train_design(PRESETS["v3"], tmp_path / "b.pt", "tiny", init=first.policy_path,
                          base="none")
    assert torch.load(second.policy_path, weights_only=True)["base"] == "scripted"
    with pytest.raises(SimError, match="policy base 'oracle' is unknown"):
        train_design(PRESETS["v5"], tmp_path / "c.pt", "tiny", base="oracle")
    assert not (tmp_path / "c.pt.train").exists()


@pytest.mark.sim
def test_train_to_threshold_stops_at_q_or_at_the_step_limit():
    from studio.learn.threshold import train_to_threshold

    # q below the script's score: reached before any training
    hit = train_to_threshold(PRESETS["v5"], -1.0, eval_goals=1, envs_per_instance=1,
                             max_steps=900)
    assert hit.reached and hit.steps == 0 and len(hit.history) == 1
    # q out of reach: trains to the limit and scores there as well
    miss = train_to_threshold(PRESETS["v5"], 101.0, check_every=900, eval_goals=1,
                              envs_per_instance=1, max_steps=1800)
    assert not miss.reached and miss.steps == 1800
    assert [h["steps"] for h in miss.history] == [0.0, 900.0, 1800.0]
    assert all(0.0 <= h["auc"] <= 100.0 for h in miss.history)


def test_a_new_residual_starts_at_its_script_with_the_noise_of_each_block(pen_task):
    """The hand's cap is its whole range, yet the untrained policy is the script exactly and
    its exploration noise on the correction is RESIDUAL_INIT_STD, block by block."""
    from studio.learn.ppo import new_state
    from studio.learn.ppo_defaults import RESIDUAL_MEAN_COEF, default_ppo
    from studio.policies.residual import RESIDUAL_INIT_STD, RESIDUAL_SCALE, scale_vector

    assert RESIDUAL_SCALE["hand"] == 1.0
    config = default_ppo("scripted", pen_task.layout)
    model = new_state(pen_task.layout.obs_dim, pen_task.layout.act_dim, config).model
    obs = np.random.default_rng(0).normal(size=(5, pen_task.layout.obs_dim))
    assert np.all(model.act(obs) == 0.0)
    sigma = model.dist(torch.as_tensor(obs, dtype=torch.float32)).stddev[0].detach().numpy()
    noise = sigma * scale_vector(pen_task.layout)
    # The network works in units of its noise: log std 0, so Adam's steps are order 1.
    assert np.all(model.log_std.detach().numpy() == 0.0)
    nm = dict(pen_task.layout.act)["mount"]
    assert noise[:nm] == pytest.approx(RESIDUAL_INIT_STD["mount"], rel=1e-5)
    assert noise[nm:] == pytest.approx(RESIDUAL_INIT_STD["hand"], rel=1e-5)
    # The network-alone policy keeps PPO's defaults.
    assert default_ppo("none", pen_task.layout).init_log_std == -0.7
    # A new residual warms its critic up for 30 iterations, at most a tenth of its
    # training; a fine-tuning (trained critic) does not. No L2 pull by default (measured).
    assert config.mean_coef == RESIDUAL_MEAN_COEF == 0.0
    assert default_ppo("scripted", pen_task.layout, 6_000_000, 252).critic_warmup == 30
    assert default_ppo("scripted", pen_task.layout, 300_000, 144).critic_warmup == 4
    assert default_ppo("scripted", pen_task.layout, 6_000_000, 252,
                       fine_tune=True).critic_warmup == 0
    assert default_ppo("none", pen_task.layout, 6_000_000, 252).critic_warmup == 0


@pytest.mark.sim
def test_fine_tuning_keeps_the_residual_scale_of_its_init(tmp_path, pen_task):
    """A grasp-v1 policy (hand scale 0.1) fine-tuned stays at 0.1: its outputs keep their
    meaning, and a resumed training reads the scale back from its config."""
    from studio.learn.trainer import read_train_config, resume, train_design
    from studio.policies.checkpoint import save_ppo_policy
    layout = pen_task.layout
    model = _zero_model(pen_task, (256, 256))  # a fine-tuning keeps PPOConfig's widths
    old = {"mount": 0.25, "hand": 0.1}
    save_ppo_policy(tmp_path / "old.pt", model, layout.to_json(), base="scripted",
                    residual_scale=old)
    tuned = train_design(PRESETS["v5"], tmp_path / "t.pt", "tiny", init=tmp_path / "old.pt")
    assert torch.load(tuned.policy_path, weights_only=True)["residual_scale"] == old
    assert read_train_config(tuned.folder)["residual_scale"] == old
    again = resume(tuned.folder)
    assert torch.load(again.policy_path, weights_only=True)["residual_scale"] == old
