"""The executor interface: run search tasks (chain.py) and deliver their messages."""

from __future__ import annotations

import sys
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable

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
        return TaskDone(task.key, should_stop(), str(exc))
    except Exception as exc:  # noqa: BLE001 - reported to the run process, which retries
        traceback.print_exc(file=sys.stderr)
        return TaskDone(task.key, should_stop(), f"{type(exc).__name__}: {exc}",
                        crashed=True)
    return TaskDone(task.key, should_stop())
