"""PPO over the batched task (cleanrl's ppo_continuous_action, read top to bottom).

GAE with the value bootstrapped where a rollout is cut; the task's episodes have a fixed length
and observe their elapsed time, so an episode's true end is terminal (no bootstrap) while a
rollout cut mid-episode bootstraps from V(s_T). Clipped surrogate, clipped value loss on
PopArt-normalized returns, a KL-adaptive learning rate for the actor and a fixed one for the
critic, minibatch epochs. `train` is one function with a progress callback
(brax's `progress_fn`, `studio.progress`) that serves the CLI, the tests, the transfer and the
UI.
"""

from __future__ import annotations

import math
import numbers
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import torch

from studio.errors import SimError
from studio.policies.networks import ActorCritic
from studio.policies.sizes import check_hidden
from studio.progress import Progress, ProgressFn
from studio.text import short

__all__ = ["THREADS_ENV", "UPDATE_THREADS", "PPOConfig", "TrainState", "VecEnv", "gae",
           "ppo_losses", "train", "update_threads"]

UPDATE_THREADS = 2
"""Torch threads of PPO's update by default; the rollout runs on one (its batches are one row
per env, too small to split). More threads may change the update's float sums in the last
digits, so a training reproduces bit for bit only on the same count."""
THREADS_ENV = "STUDIO_TORCH_THREADS"
"""Environment variable that replaces `UPDATE_THREADS` (a positive integer)."""


def update_threads() -> int:
    """Torch threads of PPO's update: `STUDIO_TORCH_THREADS` if set, else UPDATE_THREADS."""
    raw = os.environ.get(THREADS_ENV, "").strip()
    if not raw:
        return UPDATE_THREADS
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise SimError(f"{THREADS_ENV} = {short(raw)}; allowed: an integer >= 1 (default "
                       f"{UPDATE_THREADS})")
    return n


class VecEnv(Protocol):
    """What PPO needs of a batched env (studio.task.env.TaskEnv is one)."""

    def reset(self) -> np.ndarray: ...
    def step(self, action: np.ndarray) -> Any: ...  # .obs .reward .done .success


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters (defaults: cleanrl's continuous PPO, tuned for the hand task)."""

    total_steps: int = 5_000_000
    """Policy steps (env rows x control steps) to train for."""
    rollout_steps: int = 50
    """Control steps per env per iteration; 50 is one 2 s episode."""
    gamma: float = 0.99
    """Discount per control step."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    lr: float = 3e-4
    """Initial Adam learning rate; adapted to keep the KL near `target_kl`."""
    lr_range: tuple[float, float] = (1e-5, 1e-3)
    """Bounds of the adaptive learning rate."""
    epochs: int = 5
    """Passes over each rollout."""
    minibatches: int = 4
    """Minibatches per pass."""
    clip: float = 0.2
    """Surrogate and value clipping range."""
    vf_coef: float = 1.0
    """Value loss weight."""
    ent_coef: float = 0.0
    """Entropy bonus weight."""
    max_grad_norm: float = 1.0
    """Gradient norm clip."""
    target_kl: float = 0.01
    """KL per update the learning rate adapts toward (x1.5 steps)."""
    hidden: tuple[int, ...] = (256, 256)
    """Hidden layer widths of actor and critic."""
    init_log_std: float | tuple[float, ...] = -0.7
    """Initial log standard deviation of the Gaussian policy: one value, or one per action."""
    actor_gain: float = 0.01
    """Gain of the actor's output layer at initialization (0: the mean starts at 0)."""
    act_unit: float | tuple[float, ...] = 1.0
    """Unit of the actor network's output per action (`ActorCritic`): the mean and the std
    are the network's outputs times it. A residual sets it to its initial noise."""
    critic_lr: float = 5e-4
    """Adam learning rate of the critic, fixed: the KL-adaptive rate is the actor's alone
    (shared, a residual's small KL budget starved the critic, its advantages stayed noise)."""
    value_norm: bool = True
    """Train the critic on returns normalized by their running statistics (PopArt)."""
    seed: int = 0
    """Seed of the torch RNG (weights, sampling)."""
    critic_warmup: int = 0
    """Iterations at the start that train the critic alone (the actor and its noise stay
    as they are, the learning rate does not adapt): an untrained critic's advantages are
    noise, and a residual that starts at its base should not follow them."""
    mean_coef: float = 0.0
    """Weight of an L2 penalty on the actor's mean in its own units (`act_unit`, the
    residual's initial noise): coef x mean over the batch of the sum of squares. It pulls a
    residual's correction back toward 0 (its base) unless the advantages keep paying for it,
    so noise in the advantages no longer random-walks the policy away from its script; the
    correction settles where E[A eps] = 2 coef u (eps the sampled noise, in std units)."""

    def __post_init__(self) -> None:
        """Every field of its type and range (a training folder's config.json is read back
        into one): SimError naming the field, its value and what is allowed."""
        check_hidden(self.hidden, "PPO setting 'hidden'")
        for name, least in _INT_FIELDS.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or \
                    value < least:
                floor = f" >= {least}" if least > -(1 << 63) else ""
                raise SimError(f"PPO setting {name!r} = {short(value)}; allowed: an integer"
                               f"{floor}")
        for name, (low, high) in _REAL_FIELDS.items():
            given = getattr(self, name)
            many = isinstance(given, (tuple, list))
            values: tuple[Any, ...] = tuple(given) if many else (given,)
            ok = (many and len(values) == 2) if name == "lr_range" else len(values) > 0
            ok = ok and all(not isinstance(v, bool) and isinstance(v, numbers.Real) and
                            math.isfinite(v) and low <= float(v) <= high for v in values)
            if ok and name in _POSITIVE:
                ok = all(float(v) > 0 for v in values)
            if not ok:
                what = "two numbers" if name == "lr_range" else "a number or one per action" \
                    if name in ("init_log_std", "act_unit") else "a number"
                where = f"in ({low}, {high}]" if name in _POSITIVE else f"in [{low}, {high}]"
                raise SimError(f"PPO setting {name!r} = {short(given)}; allowed: {what} "
                               f"{where}")
        if not isinstance(self.value_norm, bool):
            raise SimError(f"PPO setting 'value_norm' = {short(self.value_norm)}; allowed: "
                           f"true or false")


_INT_FIELDS = {"total_steps": 0, "rollout_steps": 1, "epochs": 1, "minibatches": 1,
               "seed": -(1 << 63), "critic_warmup": 0}
_INF = math.inf
_REAL_FIELDS = {"gamma": (0.0, 1.0), "gae_lambda": (0.0, 1.0), "lr": (0.0, 1.0),
                "lr_range": (0.0, 1.0), "clip": (0.0, 10.0), "vf_coef": (0.0, _INF),
                "ent_coef": (-_INF, _INF), "max_grad_norm": (0.0, _INF),
                "target_kl": (0.0, _INF), "init_log_std": (-20.0, 20.0),
                "actor_gain": (0.0, _INF), "act_unit": (0.0, _INF), "critic_lr": (0.0, 1.0),
                "mean_coef": (0.0, _INF)}
_POSITIVE = frozenset({"lr", "lr_range", "clip", "max_grad_norm", "target_kl", "act_unit",
                       "critic_lr"})


@dataclass
class TrainState:
    """What a checkpoint of a training holds, besides the config."""

    model: ActorCritic
    optimizer: torch.optim.Optimizer
    lr: float
    iteration: int = 0
    steps: int = 0
    wall_s: float = 0.0
    curve: list[dict[str, float]] = field(default_factory=list)


def gae(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor,
        next_value: torch.Tensor, gamma: float, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalized advantage estimation.

    Args:
        rewards, values, dones: [T, B]; dones[t] marks that the episode ended at step t.
        next_value: V(s_T) for rows still running when the rollout stops, [B].
    Returns:
        (advantages, returns), each [T, B].
    """
    steps = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(steps)):
        v_next = next_value if t == steps - 1 else values[t + 1]
        live = 1.0 - dones[t]
        delta = rewards[t] + gamma * v_next * live - values[t]
        last = delta + gamma * lam * live * last
        adv[t] = last
    return adv, adv + values


def ppo_losses(new_logp: torch.Tensor, old_logp: torch.Tensor, adv: torch.Tensor,
               new_v: torch.Tensor, old_v: torch.Tensor, ret: torch.Tensor, clip: float
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(policy loss, value loss, approx KL) of a minibatch, each a scalar; inputs [M].

    Policy: -mean(min(r A, clip(r, 1-c, 1+c) A)), r = exp(new - old).
    Value: 0.5 mean(max((v - R)^2, (old_v + clip(v - old_v, -c, c) - R)^2)).
    KL: mean((r - 1) - log r) (Schulman's unbiased estimator).
    """
    log_ratio = new_logp - old_logp
    ratio = log_ratio.exp()
    pg = -torch.min(ratio * adv, torch.clamp(ratio, 1 - clip, 1 + clip) * adv).mean()
    v_clipped = old_v + torch.clamp(new_v - old_v, -clip, clip)
    vf = 0.5 * torch.max((new_v - ret) ** 2, (v_clipped - ret) ** 2).mean()
    kl = ((ratio - 1) - log_ratio).mean()
    return pg, vf, kl


def new_state(obs_dim: int, act_dim: int, config: PPOConfig,
              init: ActorCritic | None = None) -> TrainState:
    torch.manual_seed(config.seed)
    model = ActorCritic(obs_dim, act_dim, config.hidden, config.init_log_std, config.actor_gain,
                        config.act_unit)
    if init is not None:
        model.load_state_dict(init.state_dict())
    # Two parameter groups: the actor's learning rate adapts to the KL, the critic's is fixed.
    opt = torch.optim.Adam([{"params": model.actor_parameters(), "lr": config.lr},
                            {"params": list(model.critic.parameters()),
                             "lr": config.critic_lr}], eps=1e-5)
    return TrainState(model, opt, config.lr)


def train(env: VecEnv, config: PPOConfig, state: TrainState, *,
          progress_fn: ProgressFn | None = None,
          on_iteration: Callable[[TrainState], None] | None = None,
          should_stop: Callable[[], bool] | None = None) -> TrainState:
    """Run PPO on `env` from `state` until `config.total_steps`; returns the state.

    After every iteration, `on_iteration(state)` (checkpoints, evaluations) and then
    `progress_fn(Progress)` in policy steps, with namespaced metrics (`charts/success_rate`,
    `charts/episodic_return`, `losses/approx_kl`, ...).
    `should_stop()` ends training early at an iteration boundary (SIGTERM, a UI stop).
    """
    model, opt = state.model, state.optimizer
    threads = update_threads()
    obs = torch.as_tensor(env.reset(), dtype=torch.float32)
    n_env = obs.shape[0]
    steps_per_it = n_env * config.rollout_steps
    ep_return = np.zeros(n_env)
    t_start = time.perf_counter() - state.wall_s
    while state.steps < config.total_steps:
        if should_stop is not None and should_stop():
            break
        # ---- rollout -------------------------------------------------------------------
        t_it = time.perf_counter()
        buf_obs, buf_act, buf_logp, buf_val, buf_rew, buf_done = [], [], [], [], [], []
        returns, successes = [], []
        torch.set_num_threads(1)
        for _ in range(config.rollout_steps):
            with torch.no_grad():
                dist = model.dist(obs)
                action = dist.sample()
                logp = dist.log_prob(action).sum(-1)
                value = model.value(obs)
            res = env.step(action.numpy().astype(np.float64))
            buf_obs.append(obs)
            buf_act.append(action)
            buf_logp.append(logp)
            buf_val.append(value)
            buf_rew.append(torch.as_tensor(res.reward, dtype=torch.float32))
            buf_done.append(torch.as_tensor(res.done, dtype=torch.float32))
            ep_return += res.reward
            if res.done.any():
                returns.extend(ep_return[res.done].tolist())
                successes.extend(res.success[res.done].astype(float).tolist())
                ep_return[res.done] = 0.0
            obs = torch.as_tensor(res.obs, dtype=torch.float32)
        t_roll = time.perf_counter() - t_it
        # ---- advantages ------------------------------------------------------------------
        with torch.no_grad():
            next_v = model.value(obs)
        rew, val, done = torch.stack(buf_rew), torch.stack(buf_val), torch.stack(buf_done)
        adv, ret = gae(rew, val, done, next_v, config.gamma, config.gae_lambda)
        b_obs = torch.cat(buf_obs)
        b_act, b_logp = torch.cat(buf_act), torch.cat(buf_logp)
        b_adv, b_ret, b_val = adv.reshape(-1), ret.reshape(-1), val.reshape(-1)
        if config.value_norm:
            model.update_value_stats(b_ret)
        # The critic learns normalized targets (with value_norm off, v_mean 0 and v_std 1).
        v_mean, v_std = float(model.v_mean), float(model.v_std)
        b_ret, b_val = (b_ret - v_mean) / v_std, (b_val - v_mean) / v_std
        # ---- update ----------------------------------------------------------------------
        torch.set_num_threads(threads)
        warming = state.iteration < config.critic_warmup
        batch = b_obs.shape[0]
        mb = max(1, batch // config.minibatches)
        kls, pgs, vfs = [], [], []
        for _ in range(config.epochs):
            perm = torch.randperm(batch)
            for start in range(0, batch, mb):
                idx = perm[start:start + mb]
                dist = model.dist(b_obs[idx])
                new_logp = dist.log_prob(b_act[idx]).sum(-1)
                a = b_adv[idx]
                a = (a - a.mean()) / (a.std() + 1e-8)
                pg, vf, kl = ppo_losses(new_logp, b_logp[idx], a,
                                        model.value_normalized(b_obs[idx]), b_val[idx],
                                        b_ret[idx], config.clip)
                ent = dist.entropy().sum(-1).mean()
                if warming:
                    loss = config.vf_coef * vf
                else:
                    loss = pg + config.vf_coef * vf - config.ent_coef * ent
                    if config.mean_coef > 0.0:
                        unit_mean = dist.mean / model.act_unit
                        loss = loss + config.mean_coef * unit_mean.square().sum(-1).mean()
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), config.max_grad_norm)
                opt.step()
                kls.append(float(kl.detach()))
                pgs.append(float(pg.detach()))
                vfs.append(float(vf.detach()))
            # KL-adaptive learning rate, once per epoch on its mean KL (rsl_rl's schedule)
            epoch_kl = float(np.mean(kls[-config.minibatches:]))
            if warming:
                pass
            elif epoch_kl > 2.0 * config.target_kl:
                state.lr = max(config.lr_range[0], state.lr / 1.5)
            elif epoch_kl < 0.5 * config.target_kl:
                state.lr = min(config.lr_range[1], state.lr * 1.5)
            opt.param_groups[0]["lr"] = state.lr  # the actor's; the critic's stays fixed
        with torch.no_grad():  # how far the mean has moved from 0, in its own units
            mean_rms = float(model.actor(model.norm(b_obs)).square().mean().sqrt())
        model.norm.update(b_obs)  # after the update, so stored log-probs stay consistent
        state.iteration += 1
        state.steps += steps_per_it
        state.wall_s = time.perf_counter() - t_start
        metrics = {
            "global_step": float(state.steps),
            "charts/episodic_return": float(np.mean(returns)) if returns else float("nan"),
            "charts/success_rate": float(np.mean(successes)) if successes else float("nan"),
            "charts/steps_per_s": steps_per_it / max(t_roll, 1e-9),
            "charts/learning_rate": state.lr,
            "losses/policy": float(np.mean(pgs)),
            "losses/value": float(np.mean(vfs)),
            "losses/approx_kl": float(np.mean(kls)),
            "losses/std": float((model.log_std.detach().exp() * model.act_unit).mean()),
            "losses/mean_rms": mean_rms,
            "time/wall_s": state.wall_s,
        }
        state.curve.append(metrics)
        if on_iteration is not None:
            on_iteration(state)
        if progress_fn is not None:
            progress_fn(Progress(state.steps, config.total_steps, "steps", metrics))
    return state
