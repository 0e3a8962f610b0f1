"""The Policy protocol: `act(obs[N, obs_dim]) -> actions[N, act_dim]`, actions in [-1, 1]."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from studio.task.spaces import TaskLayout

__all__ = ["Policy", "layout_of"]


@runtime_checkable
class Policy(Protocol):
    """Anything that maps a batch of observations to a batch of actions in [-1, 1].

    Rows are independent episodes. The observation carries the elapsed episode fraction
    (`time` block) for phased controllers; a policy with memory (ScriptedPolicy) keys it on
    the row and resets it where `time` is 0.
    """

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions [N, act_dim] for observations [N, obs_dim] (TaskLayout order)."""
        ...


def layout_of(policy: Policy) -> TaskLayout | None:
    """The layout a policy declares (checkpoints do), else None."""
    layout = getattr(policy, "layout", None)
    return layout if isinstance(layout, TaskLayout) else None
