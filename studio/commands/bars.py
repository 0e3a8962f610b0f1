"""The terminal progress bar the sub-commands share: `studio.progress.terminal_bar`, or none."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from studio.progress import ProgressFn, terminal_bar

__all__ = ["step_bar"]


@contextlib.contextmanager
def step_bar(desc: str, enabled: bool = True) -> Iterator[ProgressFn | None]:
    """A tqdm bar on stderr (on a terminal), fed by the yielded `Progress` callback (None when
    not `enabled`); closed on leaving, whatever happened inside."""
    if not enabled:
        yield None
        return
    with terminal_bar(desc) as progress:
        yield progress
