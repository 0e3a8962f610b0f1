"""The run folder's lock: one process runs a run folder at a time (`DIR/run.lock`, flock).

The lock goes with the process, so a killed run leaves no stale lock, and readers can tell a
live run from one whose process died (its stored status still says running).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from collections.abc import Iterator
from pathlib import Path

from studio.errors import SearchError

__all__ = ["LOCK_FILE", "is_running", "run_lock"]

LOCK_FILE = "run.lock"


@contextlib.contextmanager
def run_lock(run_dir: str | os.PathLike[str], wait_s: float = 3.0) -> Iterator[None]:
    """Hold `DIR/run.lock` exclusively, waiting up to `wait_s` for a reader's brief check."""
    path = Path(run_dir) / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise SearchError(f"run {str(run_dir)!r} is already running in another "
                                      f"process (it holds {LOCK_FILE}); stop it first") from None
                time.sleep(0.1)
        yield
    finally:
        os.close(fd)


def is_running(run_dir: str | os.PathLike[str]) -> bool:
    """Whether a process holds the run folder's lock now."""
    path = Path(run_dir) / LOCK_FILE
    if not path.exists():
        return False
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False
