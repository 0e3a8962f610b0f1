"""The terminal progress bar the sub-commands share: a `Progress` callback over tqdm."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator

from studio.progress import Progress, ProgressFn

__all__ = ["step_bar"]


@contextlib.contextmanager
def step_bar(desc: str, enabled: bool = True) -> Iterator[ProgressFn | None]:
    """A tqdm bar on stderr, fed by the yielded `Progress` callback (None when not
    `enabled`); closed on leaving, whatever happened inside."""
    if not enabled:
        yield None
        return
    from tqdm import tqdm

    bar = tqdm(total=None, desc=desc, unit="step", file=sys.stderr, disable=None, leave=False)

    def progress(p: Progress) -> None:
        if bar.total != p.total:
            bar.reset(total=p.total)
        bar.n = p.done
        bar.refresh()

    try:
        yield progress
    finally:
        bar.close()
