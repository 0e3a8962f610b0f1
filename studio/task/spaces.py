"""TaskLayout: the observation and action layout a policy was built for (stored in checkpoints)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from studio.errors import SimError
from studio.model.actuation import ACTUATIONS

__all__ = [
    "LAYOUT_VERSION",
    "LEVELS",
    "Level",
    "TaskLayout",
    "check_layout",
]

Level = Literal["grasp", "reorient", "poses", "place"]
LEVELS: tuple[str, ...] = ("grasp", "reorient", "poses", "place")
LAYOUT_VERSION = 1
"""Version of the layout document; a change of meaning of any block bumps it."""


@dataclass(frozen=True)
class TaskLayout:
    """Names, order and sizes of the observation and action vectors of a task.

    A policy's checkpoint stores this; `check_layout` compares it with the task's before the
    policy runs, so a policy never reads an observation it was not trained on.
    """

    level: str
    """Task level the policy was built for: grasp, reorient, poses or place."""
    action_mode: str
    """Hand actuation: joint (16 finger servos) or tendon (12 finger actuators)."""
    obs: tuple[tuple[str, int], ...]
    """Observation blocks `(name, size)` in vector order."""
    act: tuple[tuple[str, int], ...]
    """Action blocks `(name, size)` in vector order; every action lies in [-1, 1]."""
    actuators: tuple[str, ...]
    """Actuator names in action order (mount first, then the hand)."""
    objects: tuple[str, ...]
    """Object instance names in one-hot order."""
    mount_mode: str = "delta"
    """How mount actions map to targets: `delta` (a rate, see TaskConfig.mount_speed)."""
    version: int = LAYOUT_VERSION
    """Layout document version."""

    def __post_init__(self) -> None:
        if self.level not in LEVELS:
            raise SimError(f"layout level {self.level!r} is unknown; allowed: {', '.join(LEVELS)}")
        if self.action_mode not in ACTUATIONS:
            raise SimError(
                f"layout action mode {self.action_mode!r} is unknown; "
                f"allowed: {', '.join(ACTUATIONS)}"
            )
        object.__setattr__(self, "obs", tuple((str(n), int(k)) for n, k in self.obs))
        object.__setattr__(self, "act", tuple((str(n), int(k)) for n, k in self.act))
        object.__setattr__(self, "actuators", tuple(str(a) for a in self.actuators))
        object.__setattr__(self, "objects", tuple(str(o) for o in self.objects))
        if len(self.actuators) != self.act_dim:
            raise SimError(
                f"layout has {len(self.actuators)} actuators but an action of {self.act_dim}"
            )

    @property
    def obs_dim(self) -> int:
        """Length of the observation vector."""
        return sum(k for _, k in self.obs)

    @property
    def act_dim(self) -> int:
        """Length of the action vector."""
        return sum(k for _, k in self.act)

    def obs_slice(self, name: str) -> slice:
        """Where block `name` lies in the observation vector."""
        return _slice(self.obs, name, "observation")

    def to_json(self) -> dict[str, Any]:
        return {
            "version": self.version,
            "level": self.level,
            "action_mode": self.action_mode,
            "mount_mode": self.mount_mode,
            "obs": [[n, k] for n, k in self.obs],
            "act": [[n, k] for n, k in self.act],
            "actuators": list(self.actuators),
            "objects": list(self.objects),
        }

    @classmethod
    def from_json(cls, doc: object, source: str = "layout") -> TaskLayout:
        if not isinstance(doc, Mapping):
            raise SimError(f"{source}: a task layout is a mapping, got {type(doc).__name__}")
        keys = ("level", "action_mode", "obs", "act", "actuators", "objects")
        missing = [k for k in keys if k not in doc]
        if missing:
            raise SimError(f"{source}: task layout lacks {missing[0]!r}; needs {', '.join(keys)}")
        try:
            return cls(
                level=doc["level"],
                action_mode=doc["action_mode"],
                obs=tuple((n, k) for n, k in doc["obs"]),
                act=tuple((n, k) for n, k in doc["act"]),
                actuators=tuple(doc["actuators"]),
                objects=tuple(doc["objects"]),
                mount_mode=doc.get("mount_mode", "delta"),
                version=int(doc.get("version", LAYOUT_VERSION)),
            )
        except (TypeError, ValueError) as exc:
            if isinstance(exc, SimError):
                raise
            raise SimError(f"{source}: malformed task layout: {exc}") from None


def _slice(blocks: tuple[tuple[str, int], ...], name: str, what: str) -> slice:
    start = 0
    for n, k in blocks:
        if n == name:
            return slice(start, start + k)
        start += k
    raise SimError(f"no {what} block {name!r}; blocks: {', '.join(n for n, _ in blocks)}")


def check_layout(task: TaskLayout, policy: TaskLayout, source: str = "policy") -> None:
    """Raise SimError naming the first difference between a policy's layout and the task's."""
    if policy.version != task.version:
        raise SimError(
            f"{source} has task layout version {policy.version}; this studio reads {task.version}"
        )
    if policy.action_mode != task.action_mode:
        raise SimError(
            f"{source} was built for action mode {policy.action_mode!r} but the task uses "
            f"{task.action_mode!r}; evaluate with --actuation {policy.action_mode} or use a "
            f"{task.action_mode} policy"
        )
    if policy.level != task.level:
        raise SimError(
            f"{source} was built for level {policy.level!r} but the task level is "
            f"{task.level!r}; pass --level {policy.level}"
        )
    for what, a, b in (
        ("mount mode", policy.mount_mode, task.mount_mode),
        ("observation layout", policy.obs, task.obs),
        ("action layout", policy.act, task.act),
        ("actuator order", policy.actuators, task.actuators),
        ("object order", policy.objects, task.objects),
    ):
        if a != b:
            raise SimError(f"{source} {what} differs from the task's: {_diff(a, b)}")


def _diff(a: object, b: object) -> str:
    if isinstance(a, tuple) and isinstance(b, tuple):
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            if x != y:
                return f"entry {i} is {x!r}, the task has {y!r}"
        return f"{len(a)} entries, the task has {len(b)}"
    return f"{a!r}, the task has {b!r}"
