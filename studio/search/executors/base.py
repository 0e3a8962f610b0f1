"""The executor interface: run search tasks (chain.py) and deliver their messages."""

from __future__ import annotations

import sqlite3
import sys
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable

from studio.atomic import is_disk_error
from studio.errors import StudioError
from studio.search.chain import Emit, Task
from studio.search.messages import Message, TaskDone

__all__ = ["Executor", "Sink", "WorkerFn", "run_guarded"]

Sink = Callable[[Message], None]
WorkerFn = Callable[[Task, Emit, Callable[[], bool]], None]


class Executor(ABC):
    """Runs tasks; `poll` delivers their messages to the run process's `sink`."""

    slots: int
    """Tasks that may run at once."""

    @abstractmethod
    def submit(self, task: Task) -> None: ...

    @abstractmethod
    def poll(self, sink: Sink, timeout: float) -> None:
        """Deliver the messages that arrive within `timeout` seconds."""

    def close(self) -> None:
        """Release workers (after every task is done or the run stops)."""


def run_guarded(worker_fn: WorkerFn, task: Task, emit: Emit, should_stop: Callable[[], bool]
                ) -> TaskDone:
    """Run one task; its done message (errors caught and described)."""
    try:
        worker_fn(task, emit, should_stop)
    except StudioError as exc:
        return TaskDone(task.key, should_stop(), str(exc), disk_error=is_disk_error(exc))
    except Exception as exc:  # noqa: BLE001 - reported to the run process, which retries
        if is_disk_error(exc):  # the run stops on it: one line, no traceback
            return TaskDone(task.key, should_stop(), _disk_line(exc), disk_error=True)
        traceback.print_exc(file=sys.stderr)
        return TaskDone(task.key, should_stop(), f"{type(exc).__name__}: {exc}",
                        crashed=True)
    return TaskDone(task.key, should_stop())


def _disk_line(exc: Exception) -> str:
    """One line for a disk error that is not a StudioError (a raw OSError, SQLite's: the
    inline executor commits messages to the store from inside the task)."""
    if isinstance(exc, sqlite3.Error):
        return f"the run store cannot be written ({str(exc).splitlines()[0]})"
    if isinstance(exc, OSError) and exc.strerror:
        where = f"{exc.filename!r}: " if exc.filename else ""
        return f"{where}{exc.strerror}"
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
