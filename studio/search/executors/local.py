"""The `local` executor (one spawned worker process per task) and the `inline` one (tasks run
in the run process itself: tests, debugging)."""

from __future__ import annotations

import queue as queue_mod
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from studio.search.chain import Task, run_task
from studio.search.executors.base import Executor, Sink, WorkerFn, run_guarded
from studio.search.messages import TaskDone

__all__ = ["InlineExecutor", "LocalExecutor"]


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
            sink(run_guarded(self._fn, task, sink, self._should_stop))


def _local_main(worker_fn: WorkerFn, task: Task, out: Any, stop: Any) -> None:
    """Entry point of a local worker process."""
    import signal

    try:  # die with the run process, even when it is killed with SIGKILL
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl+C reaches the run process, which stops us
    out.put(run_guarded(worker_fn, task, out.put, stop.is_set))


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
            if isinstance(msg, TaskDone):
                proc = self._running.pop(msg.key, None)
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
                    sink(TaskDone(key, self._stop.is_set(),
                               f"worker process exited with code {proc.exitcode}",
                               crashed=True))

    def close(self) -> None:
        self._stop.set()
        for proc in self._running.values():
            proc.join(timeout=60)
            if proc.is_alive():
                proc.terminate()
        self._running.clear()
