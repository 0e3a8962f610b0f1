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

Every task ends with one `{"type": "done", "key", "stopped", "error", "crashed"}` message:
`error` is None on success; `crashed` marks a failure worth retrying (a dead worker, an
unexpected exception) as opposed to a StudioError, which would fail again.
"""

from __future__ import annotations

import queue as queue_mod
import sys
import time
import traceback
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable
from typing import Any

from studio.errors import SearchError, StudioError
from studio.search.chain import Emit, Task, run_task

__all__ = ["Executor", "InlineExecutor", "LocalExecutor", "Sink", "WorkerFn", "make_executor"]

Sink = Callable[[dict[str, Any]], None]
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

    @abstractmethod
    def busy(self) -> int:
        """Tasks submitted and not done."""

    def close(self) -> None:
        """Release workers (after every task is done or the run stops)."""


def _done(key: str, stopped: bool, error: str | None = None, crashed: bool = False
          ) -> dict[str, Any]:
    return {"type": "done", "key": key, "stopped": stopped, "error": error, "crashed": crashed}


def _guarded(worker_fn: WorkerFn, task: Task, emit: Emit, should_stop: Callable[[], bool]
             ) -> dict[str, Any]:
    """Run one task; its done message (errors caught and described)."""
    try:
        worker_fn(task, emit, should_stop)
    except StudioError as exc:
        return _done(task.key, should_stop(), str(exc))
    except Exception as exc:  # noqa: BLE001 - reported to the run process, which retries
        traceback.print_exc(file=sys.stderr)
        return _done(task.key, should_stop(), f"{type(exc).__name__}: {exc}", crashed=True)
    return _done(task.key, should_stop())


class InlineExecutor(Executor):
    """Runs each task inside `poll`, in the calling process."""

    def __init__(self, should_stop: Callable[[], bool], worker_fn: WorkerFn = run_task) -> None:
        self.slots, self._should_stop, self._fn = 1, should_stop, worker_fn
        self._queue: deque[Task] = deque()

    def submit(self, task: Task) -> None:
        self._queue.append(task)

    def poll(self, sink: Sink, timeout: float) -> None:
        if self._queue:
            task = self._queue.popleft()
            sink(_guarded(self._fn, task, sink, self._should_stop))

    def busy(self) -> int:
        return len(self._queue)


def _local_main(worker_fn: WorkerFn, task: Task, out: Any, stop: Any) -> None:
    """Entry point of a local worker process."""
    import signal

    try:  # die with the run process, even when it is killed with SIGKILL
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl+C reaches the run process, which stops us
    out.put(_guarded(worker_fn, task, out.put, stop.is_set))


class LocalExecutor(Executor):
    """One spawned process per task, at most `workers` at a time."""

    def __init__(self, workers: int, should_stop: Callable[[], bool],
                 worker_fn: WorkerFn = run_task) -> None:
        import multiprocessing as mp

        self.slots, self._should_stop, self._fn = workers, should_stop, worker_fn
        self._ctx = mp.get_context("spawn")  # no fork after torch / MuJoCo threads started
        self._queue = self._ctx.Queue()
        self._stop = self._ctx.Event()
        self._running: dict[str, Any] = {}

    def submit(self, task: Task) -> None:
        p = self._ctx.Process(target=_local_main, args=(self._fn, task, self._queue, self._stop),
                              name=f"studio-search-{task.key}", daemon=True)
        p.start()
        self._running[task.key] = p

    def _deliver(self, sink: Sink, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while True:
            try:
                msg = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue_mod.Empty:
                return
            if msg["type"] == "done":
                proc = self._running.pop(msg["key"], None)
                if proc is not None:
                    proc.join(timeout=30)
            sink(msg)
            deadline = time.monotonic()  # after the first, take only what is already there

    def poll(self, sink: Sink, timeout: float) -> None:
        if self._should_stop() and not self._stop.is_set():
            self._stop.set()
        self._deliver(sink, timeout)
        for key, proc in list(self._running.items()):
            if not proc.is_alive():
                self._deliver(sink, 0.5)  # its last messages may still be in the pipe
                if key in self._running:
                    del self._running[key]
                    sink(_done(key, self._stop.is_set(),
                               f"worker process exited with code {proc.exitcode}",
                               crashed=True))

    def busy(self) -> int:
        return len(self._running)

    def close(self) -> None:
        self._stop.set()
        for proc in self._running.values():
            proc.join(timeout=60)
            if proc.is_alive():
                proc.terminate()
        self._running.clear()


def make_executor(kind: str, workers: int, should_stop: Callable[[], bool], *,
                  address: str | None = None, worker_fn: WorkerFn = run_task) -> Executor:
    """The executor named `kind` (local, inline or ray)."""
    if kind == "local":
        return LocalExecutor(workers, should_stop, worker_fn)
    if kind == "inline":
        return InlineExecutor(should_stop, worker_fn)
    if kind == "ray":
        from studio.search.ray_executor import RayExecutor

        return RayExecutor(workers, should_stop, address, worker_fn)
    raise SearchError(f"executor {kind!r} is unknown; allowed: local, inline, ray")
