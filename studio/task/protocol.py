"""The Policy protocol: `act(obs[N, obs_dim]) -> actions[N, act_dim]`, actions in [-1, 1]."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from studio.task.spaces import TaskLayout

__all__ = ["Policy", "can_branch", "layout_of", "recall", "snapshot"]


@runtime_checkable
class Policy(Protocol):
    """Anything that maps a batch of observations to a batch of actions in [-1, 1].

    Rows are independent episodes. The observation carries the elapsed episode fraction
    (`time` block) for phased controllers; a policy with memory (ScriptedPolicy) keys it on
    the row and resets it where `time` is 0.

    A policy may also declare `branchable = True` and a method `branch(index)`: the batch's
    rows become rows `index` of the current batch (an integer array; a row may be repeated),
    each keeping that row's memory mid-episode. `evaluate` uses it to run the part of an
    episode that every force level shares once per goal (`can_branch`); a policy without it
    runs every row from the start. A branchable policy with memory also has `memory()`,
    returning a snapshot of its memory, and `recall(snapshot)`, restoring it: the force sweep
    (`studio.task.sweep`) branches each round from the memory it had after the shared
    prefix (`snapshot`, `recall`).
    """

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions [N, act_dim] for observations [N, obs_dim] (TaskLayout order)."""
        ...


def layout_of(policy: Policy) -> TaskLayout | None:
    """The layout a policy declares (checkpoints do), else None."""
    layout = getattr(policy, "layout", None)
    return layout if isinstance(layout, TaskLayout) else None


def can_branch(policy: object) -> bool:
    """Whether `policy` can follow its rows into a larger batch mid-episode: it declares
    `branchable` true and has a `branch(index)` method (the Policy docstring)."""
    return (getattr(policy, "branchable", False) is True
            and callable(getattr(policy, "branch", None)))


def snapshot(policy: object) -> object:
    """A snapshot of a branchable policy's memory (its `memory()`; None without memory)."""
    memory = getattr(policy, "memory", None)
    return memory() if callable(memory) else None


def recall(policy: object, memory: object) -> None:
    """Restore a `snapshot` of `policy`'s memory (nothing to do for one without memory)."""
    restore = getattr(policy, "recall", None)
    if callable(restore):
        restore(memory)
