"""The one progress convention of long work (training, evaluation, transfer, search):
`progress_fn(Progress)` after each unit of work, as brax's `progress_fn` does for training."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

__all__ = ["Progress", "ProgressFn", "Unit", "terminal_bar"]

Unit = Literal["steps", "episodes", "stones", "candidates", "seconds"]


@dataclass(frozen=True)
class Progress:
    """Where a piece of long work stands."""

    done: int
    """Units done so far."""
    total: int
    """Units in all (0 when not known)."""
    unit: Unit
    """What is counted: policy `steps` (training), `episodes` (evaluation: episodes whose
    outcome is known, simulated or filled in by the force sweep), `stones` (transfer),
    `candidates` (search), `seconds` (a search with a wall budget: its working time)."""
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


@contextlib.contextmanager
def terminal_bar(desc: str, unit: str = "step", *, messages: bool = False,
                 tty_only: bool = True) -> Iterator[ProgressFn]:
    """A tqdm bar on stderr fed by the yielded `Progress` callback, closed on leaving whatever
    happened inside. `messages`: each `Progress.message` as the bar's postfix; `tty_only`:
    drawn only on a terminal (off in CI logs), else always (a benchmark's log shows it)."""
    from tqdm import tqdm

    bar = tqdm(total=None, desc=desc, unit=unit, file=sys.stderr,
               disable=None if tty_only else False, leave=not tty_only)

    def progress(p: Progress) -> None:
        if bar.total != p.total:
            bar.reset(total=p.total)
        bar.n = p.done
        if messages:
            bar.set_postfix_str(p.message, refresh=False)
        bar.refresh()

    try:
        yield progress
    finally:
        bar.close()
