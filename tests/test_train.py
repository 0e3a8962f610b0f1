"""PPO: GAE and losses against hand-worked numbers; a tiny training that must learn; resume."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from studio.design import PRESETS
from studio.errors import SimError
from studio.learn.ppo import PPOConfig, gae, new_state, ppo_losses, train
from studio.policies.networks import ActorCritic, RunningNorm
from studio.task.definition import TaskConfig


def test_gae_worked_example():
    # T = 3, B = 1, gamma = 0.5, lambda = 0.5, the episode ends at t = 1 (done) and a new one
    # runs at t = 2, cut by the rollout with V(s_3) = 4.
    r = torch.tensor([[1.0], [2.0], [3.0]])
    v = torch.tensor([[0.5], [1.0], [2.0]])
    d = torch.tensor([[0.0], [1.0], [0.0]])
    adv, ret = gae(r, v, d, torch.tensor([4.0]), gamma=0.5, lam=0.5)
    # t=2: delta = 3 + 0.5*4 - 2 = 3;                          A2 = 3
    # t=1: delta = 2 + 0 - 1 = 1 (terminal);                    A1 = 1
    # t=0: delta = 1 + 0.5*1.0 - 0.5 = 1; A0 = 1 + 0.5*0.5*A1 = 1.25
    assert adv[:, 0].tolist() == pytest.approx([1.25, 1.0, 3.0])
    assert ret[:, 0].tolist() == pytest.approx([1.75, 2.0, 5.0])


def test_ppo_losses_worked_example():
    # ratio = e^0.5 = 1.6487 > 1 + clip for A > 0: clipped to 1.2 -> pg = -1.2 * 2 = -2.4
    new, old = torch.tensor([0.5]), torch.tensor([0.0])
    pg, vf, kl = ppo_losses(new, old, torch.tensor([2.0]), torch.tensor([3.0]),
                            torch.tensor([1.0]), torch.tensor([2.0]), clip=0.2)
    assert float(pg) == pytest.approx(-2.4)
    # value: unclipped (3-2)^2 = 1, clipped old + 0.2 = 1.2 -> (1.2-2)^2 = 0.64; max = 1 -> 0.5
    assert float(vf) == pytest.approx(0.5)
    assert float(kl) == pytest.approx((math.exp(0.5) - 1) - 0.5)


def test_running_norm_matches_numpy():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(300, 4))
    norm = RunningNorm(4)
    for chunk in np.split(data, 3):
        norm.update(torch.as_tensor(chunk))
    assert norm.mean.numpy() == pytest.approx(data.mean(0), abs=1e-3)
    assert norm.var.numpy() == pytest.approx(data.var(0), rel=1e-3)


@pytest.fixture(scope="module")
def sphere_task():
    from studio.task.definition import TaskConfig
    from studio.task.env import Task

    # A toy task: 2 s episodes (one PPO rollout each) with the force from the start.
    return Task.for_design(PRESETS["v5"], TaskConfig(episode_s=2.0, force_onset_s=0.0),
                           objects=["sphere"], scales=[1.0])


@pytest.mark.sim
def test_tiny_training_learns(sphere_task):
    """On the sphere alone, 10k steps of PPO raise the episodic return by more than half."""
    from studio.task.env import TaskEnv

    env = TaskEnv(sphere_task, np.zeros(32, dtype=int), force=0.0, seed=0)
    config = PPOConfig(total_steps=32 * 50 * 6, seed=0)
    state = new_state(sphere_task.layout.obs_dim, sphere_task.layout.act_dim, config)
    state = train(env, config, state)
    returns = [m["charts/episodic_return"] for m in state.curve]
    assert len(returns) == 6
    assert np.mean(returns[-2:]) > 1.5 * returns[0], returns
    env.close()


def test_train_cli_resume_and_layout_errors(cli, tmp_path):
    out = tmp_path / "v5.pt"
    r = cli("train", "--design", "v5", "--out", str(out), "--budget", "tiny",
            "--gate-goals", "2")
    assert r.returncode == 0, r.stderr
    assert "gated: correction on for" in r.stderr
    folder = tmp_path / "v5.pt.train"
    assert {p.name for p in folder.iterdir()} >= {"state.pt", "curve.csv", "curve.png",
                                                  "config.json"}
    import pandas as pd

    curve = pd.read_csv(folder / "curve.csv")
    assert curve["global_step"].tolist() == [1800, 3600, 5400]
    # The shipped checkpoint carries weights, normalizer, design, layout and training record.
    doc = torch.load(out, weights_only=True)
    assert doc["kind"] == "ppo" and doc["design"]["name"] == "v5"
    assert "norm.mean" in doc["state_dict"] and doc["layout"]["action_mode"] == "joint"
    assert doc["training"]["steps"] == 5400
    assert doc["training"]["metric_version"] == TaskConfig().metric_version  # what it learned
    # A finished residual is gated on validation episodes (studio.learn.gate).
    assert doc["gate"]["goals"] == 2 and len(doc["gate"]["per_instance"]) == 18
    # Evaluate refuses it for another action mode.
    r = cli("evaluate", "--design", "v5", "--policy", str(out), "--actuation", "tendon",
            "--object", "sphere", "--goals", "1", "--forces", "2")
    assert r.returncode == 2 and "action" in r.stderr and "Traceback" not in r.stderr
    # An unknown base or level is one clear error and writes nothing.
    r = cli("train", "--design", "v5", "--out", str(tmp_path / "x.pt"), "--budget", "tiny",
            "--base", "oracle")
    assert r.returncode == 2 and "base 'oracle' is unknown; allowed: none, scripted" in r.stderr
    r = cli("train", "--design", "v5", "--out", str(tmp_path / "x.pt"), "--budget", "tiny",
            "--level", "juggle")
    assert r.returncode == 2 and "level 'juggle' is unknown" in r.stderr
    r = cli("train", "--design", "v5", "--out", str(tmp_path / "x.pt"), "--budget", "tiny",
            "--gate-goals", "1")
    assert r.returncode == 2 and "--gate-goals 1: the gate needs at least 2 goals" in r.stderr
    assert not (tmp_path / "x.pt").exists() and not (tmp_path / "x.pt.train").exists()
    # Resume of a finished training continues from its counters (nothing left to do).
    r = cli("train", "--resume", str(folder), "--no-gate")
    assert r.returncode == 0, r.stderr
    assert "after 5400 steps" in r.stderr and "gated" not in r.stderr


@pytest.mark.sim
def test_a_gated_fine_tune_puts_its_rows_on_the_gate_on_instances(tmp_path, monkeypatch):
    """gate_focus: one row on each instance the init's gate has off, the rest on those it
    has on; recorded, and rebuilt by a resume."""
    import json

    from studio.learn import trainer
    from studio.learn.gate import gate_policy

    made = []
    real = trainer.make_env

    def spy(*args, **kw):
        made.append(args[6] if len(args) > 6 else kw.get("rows_per_instance"))
        return real(*args, **kw)

    init = trainer.untrained_residual(PRESETS["v5"], tmp_path / "init.pt")
    with pytest.raises(SimError, match="its init has none"):
        trainer.train_design(PRESETS["v5"], tmp_path / "u.pt", "tiny", init=init,
                             gate_focus=True)
    gate_policy(init, {"on": ["cross3d_0.75", "pen_1"]})
    monkeypatch.setattr(trainer, "make_env", spy)
    result = trainer.train_design(PRESETS["v5"], tmp_path / "g.pt", "tiny", init=init,
                                  gate_focus=True)
    rows = json.loads((result.folder / "config.json").read_text())["focus"]["rows_per_instance"]
    assert rows["cross3d_0.75"] == rows["pen_1"] == 10  # (36 - 16) / 2
    assert {v for k, v in rows.items() if k not in ("cross3d_0.75", "pen_1")} == {1}
    assert result.steps == 18 * 2 * 50 * 3  # the budget's total
    trainer.resume(result.folder)
    assert made == [list(rows.values())] * 2
    with pytest.raises(SimError, match="focus and gate_focus"):
        trainer.train_design(PRESETS["v5"], tmp_path / "h.pt", "tiny", init=init,
                             gate_focus=True, focus=True)


def test_fine_tune_needs_a_ppo_checkpoint(tmp_path):
    from studio.policies.checkpoint import load_ppo_model
    from studio.task.env import Task

    task = Task.for_design(PRESETS["v5"], objects=["pen"], scales=[1.0])
    with pytest.raises(SimError, match="does not exist"):
        load_ppo_model(tmp_path / "missing.pt", task.layout)
    model = ActorCritic(task.layout.obs_dim, task.layout.act_dim, (8,))
    from studio.policies.checkpoint import save_ppo_policy

    save_ppo_policy(tmp_path / "p.pt", model, task.layout.to_json())
    assert load_ppo_model(tmp_path / "p.pt", task.layout).hidden == (8,)


@pytest.mark.sim
def test_critic_warmup_trains_the_critic_alone(sphere_task):
    """During `critic_warmup` iterations the actor and its noise keep their values, the
    learning rate does not adapt, and the critic moves; afterwards the actor trains."""
    from studio.task.env import TaskEnv

    env = TaskEnv(sphere_task, np.zeros(16, dtype=int), force=0.0, seed=0)
    config = PPOConfig(total_steps=16 * 50 * 2, seed=0, critic_warmup=2)
    state = new_state(sphere_task.layout.obs_dim, sphere_task.layout.act_dim, config)
    actor = [p.detach().clone() for p in state.model.actor.parameters()]
    critic = [p.detach().clone() for p in state.model.critic.parameters()]
    log_std = state.model.log_std.detach().clone()
    state = train(env, config, state)
    assert all(torch.equal(a, b) for a, b in zip(actor, state.model.actor.parameters()))
    assert torch.equal(log_std, state.model.log_std)
    assert not all(torch.equal(a, b) for a, b in zip(critic, state.model.critic.parameters()))
    assert state.lr == config.lr
    state = train(env, replace(config, total_steps=16 * 50 * 3), state)  # iteration 3
    assert not all(torch.equal(a, b) for a, b in zip(actor, state.model.actor.parameters()))
    env.close()


@pytest.mark.sim
def test_the_critic_keeps_its_own_learning_rate_and_learns_normalized_returns(sphere_task):
    """The KL-adaptive rate moves the actor's parameter group only; the critic's stays at
    `critic_lr`, and the value statistics follow the returns (PopArt)."""
    from studio.task.env import TaskEnv

    env = TaskEnv(sphere_task, np.zeros(16, dtype=int), force=0.0, seed=0)
    # A target KL this small makes the actor's rate fall at every epoch.
    config = PPOConfig(total_steps=16 * 50 * 2, seed=0, target_kl=1e-9, critic_lr=7e-4)
    state = new_state(sphere_task.layout.obs_dim, sphere_task.layout.act_dim, config)
    actor_group, critic_group = state.optimizer.param_groups
    assert {id(p) for p in actor_group["params"]} == {id(p) for p in
                                                       state.model.actor_parameters()}
    state = train(env, config, state)
    assert state.lr < config.lr and actor_group["lr"] == state.lr
    assert critic_group["lr"] == 7e-4
    assert int(state.model.v_updates) == 2
    assert float(state.model.v_mean) != 0.0 and float(state.model.v_std) != 1.0
    env.close()


class _NoiseEnv:
    """Rewards that no action changes: every advantage PPO sees is noise."""

    def __init__(self, rows: int = 64, obs_dim: int = 4, seed: int = 0) -> None:
        self.rng, self.rows, self.obs_dim, self.t = np.random.default_rng(seed), rows, obs_dim, 0

    def reset(self) -> np.ndarray:
        return self.rng.normal(size=(self.rows, self.obs_dim))

    def step(self, action: np.ndarray):
        from types import SimpleNamespace

        self.t += 1
        done = np.full(self.rows, self.t % 50 == 0)
        return SimpleNamespace(obs=self.reset(), reward=self.rng.normal(size=self.rows),
                               done=done, success=np.zeros(self.rows, dtype=bool))


@pytest.mark.parametrize("coef", [0.0, 0.5])
@pytest.mark.sim
def test_the_mean_penalty_keeps_a_residual_at_its_base_when_nothing_pays(coef):
    """On advantages that are pure noise the KL-adaptive rate still takes a full step per
    update, so a residual's mean random-walks away from 0; the L2 penalty on the mean (in
    noise units) holds it near 0. The metric `losses/mean_rms` reports the distance."""
    config = PPOConfig(total_steps=64 * 50 * 12, seed=0, init_log_std=0.0, actor_gain=0.0,
                       act_unit=0.01, hidden=(32, 32), mean_coef=coef)
    state = train(_NoiseEnv(), config, new_state(4, 2, config))
    rms = [row["losses/mean_rms"] for row in state.curve]
    if coef == 0.0:
        assert rms[-1] > 0.2  # the unpenalized mean drifted by a fifth of its noise or more
    else:
        assert max(rms) < 0.08


def test_focus_rows_weigh_the_instances_the_script_fails():
    from studio.learn.trainer import focus_rows

    # Weights 0.25, 1.25, 0.75 of 12 rows: 1.33, 6.67, 4.0 -> 1, 7, 4 (largest remainder).
    assert focus_rows({"a": 100.0, "b": 0.0, "c": 50.0}, 4) == [1, 7, 4]
    rows = focus_rows({f"i{k}": 100.0 * (k % 2) for k in range(18)}, 14)
    assert sum(rows) == 18 * 14 and min(rows) >= 1
    assert all(rows[k] > rows[k + 1] for k in range(0, 18, 2))  # failing ones get more


@pytest.mark.sim
def test_a_focused_training_records_its_rows_and_resumes_with_them(tmp_path, monkeypatch):
    """--focus: the script's per-instance M on a pre-evaluation sets the rows per instance;
    the config records them, the env has them, and a resume rebuilds the same env."""
    import json

    from studio.learn import trainer

    monkeypatch.setattr(trainer, "FOCUS_GOALS", 1)  # 198 pre-evaluation episodes
    made = []
    real = trainer.make_env

    def spy(*args, **kw):
        made.append(args[6] if len(args) > 6 else kw.get("rows_per_instance"))
        return real(*args, **kw)

    monkeypatch.setattr(trainer, "make_env", spy)
    result = trainer.train_design(PRESETS["v5"], tmp_path / "f.pt", "tiny", focus=True)
    focus = json.loads((result.folder / "config.json").read_text())["focus"]
    rows = list(focus["rows_per_instance"].values())
    m = list(focus["base_per_instance"].values())
    assert sum(rows) == 18 * 2 and result.steps == 18 * 2 * 50 * 3  # the budget's total
    assert rows == trainer.focus_rows(focus["base_per_instance"], 2)
    assert rows[int(np.argmin(m))] >= rows[int(np.argmax(m))]
    trainer.resume(result.folder)
    assert made == [rows, rows]
    with pytest.raises(SimError, match="has no script"):
        trainer.train_design(PRESETS["v5"], tmp_path / "g.pt", "tiny", focus=True, base="none")


def test_learning_curve_points_are_paired_with_the_script(sphere_task, tmp_path):
    """A residual's curve point carries M - M(script) with its paired SE on the same
    episodes; the untrained residual is its script exactly (difference 0); the plot gets a
    fourth panel for it."""
    import pandas as pd

    from studio.learn.curve import evaluate_point, script_point, write_curve
    from studio.learn.ppo_defaults import default_ppo
    from studio.policies.residual import RESIDUAL_SCALE

    layout = sphere_task.layout
    model = new_state(layout.obs_dim, layout.act_dim, default_ppo("scripted", layout)).model
    meta = {"base": "scripted", "residual_scale": dict(RESIDUAL_SCALE)}
    script = script_point(sphere_task, meta, 2)
    row = evaluate_point(sphere_task, model, meta, 0, 2, script)
    assert row["eval/auc"] == pytest.approx(script.auc)
    assert row["eval/vs_script"] == 0.0 and row["eval/vs_script_se"] == 0.0
    assert script_point(sphere_task, {"base": "none"}, 2) is None
    later = {**row, "global_step": 100.0, "eval/vs_script": 2.5, "eval/vs_script_se": 1.0,
             "charts/success_rate": 0.5, "charts/episodic_return": 300.0}
    write_curve([row, later], tmp_path)
    curve = pd.read_csv(tmp_path / "curve.csv")
    assert curve["eval/vs_script"].tolist() == [0.0, 2.5]
    assert (tmp_path / "curve.png").stat().st_size > 10_000


def test_the_update_threads_come_from_one_setting(monkeypatch):
    from studio.learn.ppo import THREADS_ENV, UPDATE_THREADS, update_threads

    monkeypatch.delenv(THREADS_ENV, raising=False)
    assert update_threads() == UPDATE_THREADS == 2
    monkeypatch.setenv(THREADS_ENV, " 3 ")
    assert update_threads() == 3
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv(THREADS_ENV, bad)
        with pytest.raises(SimError, match=f"STUDIO_TORCH_THREADS = '{bad}'; allowed: an "
                                           r"integer >= 1 \(default 2\)"):
            update_threads()


def test_hand_noise_sets_a_new_residual_s_exploration_and_is_checked():
    from studio.design import PRESETS
    from studio.learn.ppo_defaults import default_ppo
    from studio.policies.residual import RESIDUAL_INIT_STD, RESIDUAL_SCALE
    from studio.task.env import Task

    layout = Task.for_design(PRESETS["v5"], objects=["sphere"], scales=[1.0]).layout
    blocks = [name for name, k in layout.act for _ in range(k)]
    base = default_ppo("scripted", layout).act_unit
    wider = default_ppo("scripted", layout, noise={"hand": 0.05}).act_unit
    for name, a, b in zip(blocks, base, wider, strict=True):
        want = 0.05 if name == "hand" else RESIDUAL_INIT_STD[name]
        assert b == pytest.approx(want / RESIDUAL_SCALE[name])
        assert a == pytest.approx(RESIDUAL_INIT_STD[name] / RESIDUAL_SCALE[name])
    from studio.cli import main

    assert main(["train", "--design", "v5", "--out", "x.pt", "--hand-noise", "2"]) == 2
    assert main(["train", "--design", "v5", "--out", "x.pt", "--hand-noise", "0.05",
                 "--init", "y.pt"]) == 2
