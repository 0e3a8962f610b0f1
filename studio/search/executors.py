"""Executors run tasks (chain.py) and hand their messages to the run process, which alone
writes the store.

- `local` (default): one spawned worker process per task, `workers` at a time; messages come
  back over a queue as each stone finishes. A worker dies with the run process (Linux
  PR_SET_PDEATHSIG), ignores Ctrl+C (the run process stops it through an event).
- `inline`: tasks run in the run process itself, one at a time (tests, debugging).
- `ray`: one Ray task per chain (`pip install 'dash-studio[ray]'`), retried by Ray when its
  worker dies (`max_retries`); its messages arrive when the task ends. The run folder must be
  on storage every Ray node sees.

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

__all__ = ["Executor", "InlineExecutor", "LocalExecutor", "RayExecutor", "WorkerFn",
           "make_executor"]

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


class _StopFlag:
    """A Ray actor the run process sets to stop its tasks."""

    def __init__(self) -> None:
        self.value = False

    def set(self) -> None:
        self.value = True

    def get(self) -> bool:
        return self.value


def _ray_main(worker_fn: WorkerFn, task: Task, flag: Any) -> list[dict[str, Any]]:
    """A Ray task: run one task, return its messages (the done message last)."""
    import ray

    last = {"t": 0.0, "v": False}

    def should_stop() -> bool:  # ask the flag actor at most every 2 s
        if not last["v"] and time.monotonic() - last["t"] > 2.0:
            last["t"], last["v"] = time.monotonic(), bool(ray.get(flag.get.remote()))
        return bool(last["v"])

    msgs: list[dict[str, Any]] = []
    msgs.append(_guarded(worker_fn, task, msgs.append, should_stop))
    return msgs


class RayExecutor(Executor):
    """One Ray task per chain on a local or remote Ray cluster."""

    def __init__(self, workers: int, should_stop: Callable[[], bool], address: str | None,
                 retries: int, worker_fn: WorkerFn = run_task) -> None:
        try:
            import ray
        except ImportError:
            raise SearchError("executor 'ray' needs the ray package: pip install "
                              "'dash-studio[ray]' (or 'ray[default]'), or use --executor "
                              "local") from None
        self._ray, self.slots, self._should_stop, self._fn = ray, workers, should_stop, worker_fn
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
        self._flag = ray.remote(_StopFlag).remote()
        self._remote = ray.remote(max_retries=retries, num_cpus=1)(_ray_main)
        self._refs: dict[Any, str] = {}
        self._stopped = False

    def submit(self, task: Task) -> None:
        self._refs[self._remote.remote(self._fn, task, self._flag)] = task.key

    def poll(self, sink: Sink, timeout: float) -> None:
        ray = self._ray
        if self._should_stop() and not self._stopped:
            self._stopped = True
            self._flag.set.remote()
        if not self._refs:
            return
        ready, _ = ray.wait(list(self._refs), num_returns=1, timeout=timeout)
        for ref in ready:
            key = self._refs.pop(ref)
            try:
                msgs = ray.get(ref)
            except ray.exceptions.RayError as exc:  # the task failed after its retries
                msgs = [_done(key, self._stopped, f"ray task failed: "
                              f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}",
                              crashed=True)]
            for msg in msgs:
                sink(msg)

    def busy(self) -> int:
        return len(self._refs)

    def close(self) -> None:
        self._refs.clear()


def make_executor(kind: str, workers: int, should_stop: Callable[[], bool], *,
                  address: str | None = None, retries: int = 2,
                  worker_fn: WorkerFn = run_task) -> Executor:
    """The executor named `kind` (local, inline or ray)."""
    if kind == "local":
        return LocalExecutor(workers, should_stop, worker_fn)
    if kind == "inline":
        return InlineExecutor(should_stop, worker_fn)
    if kind == "ray":
        return RayExecutor(workers, should_stop, address, retries, worker_fn)
    raise SearchError(f"executor {kind!r} is unknown; allowed: local, inline, ray")
