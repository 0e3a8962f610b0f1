"""The one progress convention of long work (training, evaluation, transfer, search):
`progress_fn(Progress)` after each unit of work, as brax's `progress_fn` does for training."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

__all__ = ["Progress", "ProgressFn", "Unit"]

Unit = Literal["steps", "stones", "candidates"]


@dataclass(frozen=True)
class Progress:
    """Where a piece of long work stands."""

    done: int
    """Units done so far."""
    total: int
    """Units in all (0 when not known)."""
    unit: Unit
    """What is counted: policy `steps` (training, evaluation), `stones` (transfer),
    `candidates` (search)."""
    metrics: Mapping[str, float] = field(default_factory=dict)
    """Namespaced figures of the latest unit (`charts/success_rate`, `transfer/auc`,
    `search/best_auc`, ...)."""
    message: str = ""
    """One line on what just happened."""
    result: Any = None
    """The result that just finished, where the work yields results one at a time (a
    transfer's `StoneRecord`); None otherwise."""

    @property
    def fraction(self) -> float:
        """done / total in [0, 1] (0 while total is unknown)."""
        return min(1.0, self.done / self.total) if self.total > 0 else 0.0


ProgressFn = Callable[[Progress], None]
"""Called after each unit of work, on the thread doing it: keep it cheap."""
