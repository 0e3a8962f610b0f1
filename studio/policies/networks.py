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
    """Gaussian policy N(mu(s), diag(exp(log_std))) and value V(s) on normalized observations.

    Actions are sampled unbounded; the task clips them to [-1, 1]. The deterministic action
    used for evaluation is the clipped mean.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (256, 256),
                 init_log_std: float | Sequence[float] = -0.7, actor_gain: float = 0.01
                 ) -> None:
        """`init_log_std`: one value for every action or one per action; `actor_gain`: gain
        of the actor's output layer (0: the mean action starts at exactly 0)."""
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = obs_dim, act_dim, tuple(hidden)
        self.norm = RunningNorm(obs_dim)
        self.actor = _mlp(obs_dim, self.hidden, act_dim, actor_gain)
        self.critic = _mlp(obs_dim, self.hidden, 1, 1.0)
        log_std = torch.as_tensor(init_log_std, dtype=torch.float32)
        if log_std.ndim == 0:
            log_std = log_std.expand(act_dim)
        if log_std.shape != (act_dim,):
            raise ValueError(f"init_log_std has {log_std.numel()} values for {act_dim} actions")
        self.log_std = nn.Parameter(log_std.clone())

    def dist(self, obs: torch.Tensor) -> torch.distributions.Normal:
        mu = self.actor(self.norm(obs))
        return torch.distributions.Normal(mu, self.log_std.exp().expand_as(mu))

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(self.norm(obs)).squeeze(-1)

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action for evaluation: the clipped mean, [N, act_dim]."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        return torch.clamp(self.actor(self.norm(x)), -1.0, 1.0).numpy().astype(float)

    def config(self) -> dict[str, Any]:
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "hidden": list(self.hidden)}
