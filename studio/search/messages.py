"""Messages a search task sends back to the run process, which alone writes the store.

Frozen, picklable dataclasses (they cross process queues and Ray's object store). Every task
ends with exactly one `TaskDone`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from studio.search.transfer import StoneRecord

__all__ = ["Confirmed", "Message", "SeedScored", "StoneDone", "TaskDone"]


@dataclass(frozen=True)
class SeedScored:
    """An initial-pool design scored with its expert."""

    design_id: int
    """designs.id of the seed."""
    auc: float
    """M [%]."""
    success_at_zero: float
    """S(0)."""
    per_object: dict[str, float] = field(default_factory=dict)
    """M per object [%]."""
    curve: list[dict[str, float]] = field(default_factory=list)
    """S(F) points."""
    wall_s: float = 0.0
    """Evaluation time [s]."""
    auc_se: float | None = None
    """Standard error of M over goals [%] (None at one goal)."""

    def scores(self) -> dict[str, Any]:
        """The store's score columns."""
        return asdict(self)


@dataclass(frozen=True)
class Confirmed:
    """A design re-scored at the reporting goal count: its confirmed score, or with
    `held_out` its validated score (held-out episodes)."""

    design_id: int
    """designs.id."""
    auc: float
    """M [%]."""
    success_at_zero: float
    """S(0)."""
    goals: int
    """Goals per instance and force level."""
    seed: int
    """Episode seed (the run's: every design sees the same episodes)."""
    per_goal: list[float]
    """M of each goal index [%], [goals] (their mean is `auc`)."""
    auc_se: float | None = None
    """Standard error of M over goals [%]."""
    per_object: dict[str, float] = field(default_factory=dict)
    """M per object [%]."""
    curve: list[dict[str, float]] = field(default_factory=list)
    """S(F) points."""
    wall_s: float = 0.0
    """Evaluation time [s]."""
    held_out: bool = False
    """A validation (`SearchConfig.validation_seed`), not a confirmation."""

    def scores(self) -> dict[str, Any]:
        """The fields `RunStore.set_confirmed` (and `set_validated`) take."""
        return asdict(self)


@dataclass(frozen=True)
class StoneDone:
    """One finished stepping stone of a candidate's chain."""

    candidate_id: int
    """candidates.id."""
    stone: int
    """Stone number along the whole chain (1 = first step from the source)."""
    offset: int
    """Stones recorded before this chain segment started."""
    record: StoneRecord
    """What happened at the stone."""
    vector: list[float]
    """The stone's normalized design vector."""
    policy_sha256: str
    """sha256 of the stone's policy file."""


@dataclass(frozen=True)
class TaskDone:
    """The end of a task."""

    key: str
    """The task's key (`seed:<id>`, `confirm:<id>` or `chain:<id>`)."""
    stopped: bool
    """Whether the run was stopping when the task ended."""
    error: str | None = None
    """None on success, else a one-line description."""
    crashed: bool = False
    """A failure worth retrying (a dead worker, an unexpected exception), as opposed to a
    StudioError, which would fail again."""
    disk_error: bool = False
    """The failure was the disk refusing a write (full, over quota, I/O error:
    `studio.atomic.is_disk_error`), not the task's fault: the run stops, and its resume
    does the task again."""


Message = SeedScored | Confirmed | StoneDone | TaskDone
