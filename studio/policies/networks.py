"""Actor-critic networks for PPO: a Gaussian MLP policy, an MLP value, a running normalizer."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

__all__ = ["ActorCritic", "RunningNorm"]


class RunningNorm(nn.Module):
    """Running mean and variance of observations (Chan's parallel update), clipped output.

    Buffers are part of the state dict, so a checkpoint carries the normalizer.
    """

    mean: torch.Tensor
    var: torch.Tensor
    count: torch.Tensor

    def __init__(self, dim: int, clip: float = 5.0, eps: float = 1e-4) -> None:
        super().__init__()
        self.clip = clip
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(eps, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Fold a batch [B, dim] into the statistics."""
        x = x.to(torch.float64)
        b_mean, b_var, b = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        delta = b_mean - self.mean
        total = self.count + b
        self.mean += delta * b / total
        m2 = self.var * self.count + b_var * b + delta.pow(2) * self.count * b / total
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        std = torch.sqrt(self.var + 1e-8).to(x.dtype)
        return torch.clamp((x - self.mean.to(x.dtype)) / std, -self.clip, self.clip)


def _mlp(inp: int, hidden: tuple[int, ...], out: int, out_gain: float) -> nn.Sequential:
    layers: list[nn.Module] = []
    width = inp
    for h in hidden:
        lin = nn.Linear(width, h)
        nn.init.orthogonal_(lin.weight, np.sqrt(2))
        nn.init.zeros_(lin.bias)
        layers += [lin, nn.ELU()]
        width = h
    last = nn.Linear(width, out)
    nn.init.orthogonal_(last.weight, out_gain)
    nn.init.zeros_(last.bias)
    layers.append(last)
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """Gaussian policy N(mu(s), diag(sigma)) and value V(s) on normalized observations.

    Actions are sampled unbounded; the task clips them to [-1, 1]. The deterministic action
    used for evaluation is the clipped mean.

    Units. The actor's network works in units of `act_unit` per action: mu = act_unit *
    actor(s) and sigma = act_unit * exp(log_std). A residual policy whose noise must be small
    (0.01 of a joint's range) sets `act_unit` to that noise, so its network, its log std (0)
    and Adam's step sizes all live at order 1: in raw units, Adam's smallest steps moved such
    a mean by several sigma per update and the KL-adaptive learning rate sat at its floor.
    The critic predicts returns normalized by their running mean and std (`v_mean`, `v_std`,
    PopArt: van Hasselt et al. 2016, which rescales the output layer whenever the statistics
    move, so V(s) itself does not jump). Old checkpoints without these buffers load with
    unit scales (their networks were trained in raw units).
    """

    act_unit: torch.Tensor
    v_mean: torch.Tensor
    v_std: torch.Tensor
    v_updates: torch.Tensor
    OPTIONAL_BUFFERS = {"act_unit": 1.0, "v_mean": 0.0, "v_std": 1.0, "v_updates": 0}
    """Buffers a checkpoint may lack (written before they existed), with their defaults."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (256, 256),
                 init_log_std: float | Sequence[float] = -0.7, actor_gain: float = 0.01,
                 act_unit: float | Sequence[float] = 1.0) -> None:
        """`init_log_std`: one value for every action or one per action (in `act_unit`s);
        `actor_gain`: gain of the actor's output layer (0: the mean action starts at
        exactly 0); `act_unit`: one value or one per action (class docstring)."""
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = obs_dim, act_dim, tuple(hidden)
        self.norm = RunningNorm(obs_dim)
        self.actor = _mlp(obs_dim, self.hidden, act_dim, actor_gain)
        self.critic = _mlp(obs_dim, self.hidden, 1, 1.0)
        self.log_std = nn.Parameter(self._per_action(init_log_std, "init_log_std").clone())
        unit = self._per_action(act_unit, "act_unit")
        if not bool(torch.all(unit > 0)):
            raise ValueError("act_unit must be > 0 for every action")
        self.register_buffer("act_unit", unit.clone())
        self.register_buffer("v_mean", torch.zeros((), dtype=torch.float64))
        self.register_buffer("v_std", torch.ones((), dtype=torch.float64))
        self.register_buffer("v_updates", torch.zeros((), dtype=torch.int64))

    def _per_action(self, value: float | Sequence[float], name: str) -> torch.Tensor:
        t = torch.as_tensor(value, dtype=torch.float32)
        if t.ndim == 0:
            t = t.expand(self.act_dim)
        if t.shape != (self.act_dim,):
            raise ValueError(f"{name} has {t.numel()} values for {self.act_dim} actions")
        return t

    def load_state_dict(self, state_dict: Any, strict: bool = True, assign: bool = False
                        ) -> Any:
        """As nn.Module's, with `OPTIONAL_BUFFERS` defaulted when the dict lacks them."""
        sd = dict(state_dict)
        for name, default in self.OPTIONAL_BUFFERS.items():
            if name not in sd:
                sd[name] = torch.full_like(getattr(self, name), default)
        return super().load_state_dict(sd, strict=strict, assign=assign)

    def dist(self, obs: torch.Tensor) -> torch.distributions.Normal:
        mu = self.actor(self.norm(obs)) * self.act_unit
        sigma = (self.log_std.exp() * self.act_unit).expand_as(mu)
        return torch.distributions.Normal(mu, sigma)

    def value_normalized(self, obs: torch.Tensor) -> torch.Tensor:
        """The critic's output: (V(s) - v_mean) / v_std, [N]."""
        return self.critic(self.norm(obs)).squeeze(-1)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V(s) in return units, [N]."""
        v = self.value_normalized(obs)
        return v * self.v_std.to(v.dtype) + self.v_mean.to(v.dtype)

    @torch.no_grad()
    def update_value_stats(self, returns: torch.Tensor, decay: float = 0.99) -> None:
        """Fold a batch of return targets into `v_mean`/`v_std` (exponential moving average,
        `decay` per update; the first batch sets them) and rescale the critic's output layer
        so V(s) is unchanged (PopArt's preserving step)."""
        r = returns.to(torch.float64)
        w = 0.0 if int(self.v_updates) == 0 else decay
        mean = w * self.v_mean + (1 - w) * r.mean()
        sq = w * (self.v_std ** 2 + self.v_mean ** 2) + (1 - w) * (r ** 2).mean()
        std = torch.sqrt(torch.clamp(sq - mean ** 2, min=1e-4))
        last = self.critic[-1]
        assert isinstance(last, nn.Linear)
        old_mean, old_std = self.v_mean.clone(), self.v_std.clone()
        last.weight.mul_((old_std / std).to(last.weight.dtype))
        last.bias.copy_(((old_std * last.bias.to(torch.float64) + old_mean - mean) / std)
                        .to(last.bias.dtype))
        self.v_mean.copy_(mean)
        self.v_std.copy_(std)
        self.v_updates += 1

    def actor_parameters(self) -> list[nn.Parameter]:
        """What the policy loss trains: the actor's weights and the log std."""
        return [*self.actor.parameters(), self.log_std]

    branchable = True
    """Its deterministic action has no memory: rows may branch (`studio.task.protocol`)."""

    def branch(self, index: np.ndarray) -> None:
        """Nothing to carry: the action is a function of the observation."""

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action for evaluation: the clipped mean, [N, act_dim]."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        mu = self.actor(self.norm(x)) * self.act_unit
        return torch.clamp(mu, -1.0, 1.0).numpy().astype(float)

    def config(self) -> dict[str, Any]:
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "hidden": list(self.hidden)}
