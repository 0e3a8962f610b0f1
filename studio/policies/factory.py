"""make_policy: a policy from its CLI name (`none`, `scripted`) or a checkpoint file."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from studio.errors import SimError
from studio.policies.builtin import HoldStill, ScriptedPolicy
from studio.policies.checkpoint import load_policy
from studio.task.protocol import Policy

if TYPE_CHECKING:
    from studio.task.env import Task

__all__ = ["make_policy"]


def make_policy(ref: str, task: Task) -> Policy:
    """A policy from its CLI name: `none` (HoldStill), `scripted`, or a checkpoint file.

    Args:
      ref: `none`, `scripted` or the path of a checkpoint written by training.
      task: the `studio.task.env.Task` the policy will run on; its layout is checked against a
        checkpoint's.
    """
    if ref == "none":
        return HoldStill(task.hold_action())
    if ref == "scripted":
        return ScriptedPolicy(task)
    path = Path(ref)
    if not path.exists():
        raise SimError(f"policy {ref!r} is neither none, scripted nor an existing checkpoint file")
    return load_policy(path, task)
