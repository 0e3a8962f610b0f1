"""Executors run tasks (chain.py) and hand their messages to the run process, which alone
writes the store.

- `local` (default): one spawned worker process per task, `workers` at a time; messages come
  back over a queue as each stone finishes. A worker dies with the run process (Linux
  PR_SET_PDEATHSIG), ignores Ctrl+C (the run process stops it through an event).
- `inline`: tasks run in the run process itself, one at a time (tests, debugging).
- `ray`: one Ray generator task per chain (`pip install 'dash-studio[ray]'`) on a private
  local Ray instance or a cluster (`address`); messages stream back as each stone finishes.
  A task whose worker dies ends with a crashed done message, and the run retries it from
  its last committed stone. The run folder must be on storage every Ray node sees.

Every task ends with one `TaskDone` message (`studio.search.messages`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

from studio.errors import SearchError
from studio.search.chain import run_task
from studio.search.executors.base import Executor, Sink, WorkerFn, run_guarded
from studio.search.executors.local import InlineExecutor, LocalExecutor
from studio.search.messages import Message, SeedScored, StoneDone, TaskDone

__all__ = ["EXECUTORS", "Executor", "ExecutorName", "InlineExecutor", "LocalExecutor", "Message",
           "SeedScored", "Sink", "StoneDone", "TaskDone", "WorkerFn", "make_executor",
           "run_guarded"]

ExecutorName = Literal["local", "inline", "ray"]
EXECUTORS: tuple[str, ...] = ("local", "inline", "ray")
"""Executor names, the CLI's and the UI's choices."""


def make_executor(kind: str, workers: int, should_stop: Callable[[], bool], *,
                  address: str | None = None, worker_fn: WorkerFn = run_task) -> Executor:
    """The executor named `kind` (local, inline or ray)."""
    if kind == "local":
        return LocalExecutor(workers, should_stop, worker_fn)
    if kind == "inline":
        return InlineExecutor(should_stop, worker_fn)
    if kind == "ray":
        from studio.search.executors.ray_engine import RayExecutor

        return RayExecutor(workers, should_stop, address, worker_fn)
    raise SearchError(f"executor {kind!r} is unknown; allowed: {', '.join(EXECUTORS)}")
