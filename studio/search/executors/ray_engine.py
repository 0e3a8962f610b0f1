"""The `ray` executor: one Ray generator task per transfer chain (`pip install '.[ray]'`).

Messages are `studio.search.messages`. Tasks stream a message per stone;
the run process alone writes the store. Ray's own task retries are off (a rerun would start
the chain from its first stone and rewrite policy files whose sha256 the store holds); a task
whose worker died ends with a crashed done message and the run retries it from its last
committed stone (SearchConfig.retries).
"""

from __future__ import annotations

import queue as queue_mod
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

from studio.errors import SearchError
from studio.search.chain import Task, run_task
from studio.search.executors.base import Executor, Sink, WorkerFn, run_guarded
from studio.search.messages import Message, TaskDone

__all__ = ["RayExecutor", "require_ray"]


class _StopFlag:
    """A Ray actor the run process sets to stop its tasks."""

    def __init__(self) -> None:
        self.value = False

    def set(self) -> None:
        self.value = True

    def get(self) -> bool:
        return self.value


_FLAG_EVERY_S = 2.0
"""How often a Ray task asks the stop flag [s]."""
_OBJECT_STORE_BYTES = 128 << 20
"""Object store of a private local Ray [bytes]: tasks return only small messages, and a
container's /dev/shm is often small."""


def _ray_main(worker_fn: WorkerFn, task: Task, flag: Any) -> Iterator[Message]:
    """A Ray generator task: run one task in a thread, yield its messages as they come (the
    done message last)."""
    import ray

    out: queue_mod.SimpleQueue[Message] = queue_mod.SimpleQueue()
    last = {"t": 0.0, "v": False}

    def should_stop() -> bool:  # ask the flag actor at most every _FLAG_EVERY_S
        if not last["v"] and time.monotonic() - last["t"] > _FLAG_EVERY_S:
            try:
                value = bool(ray.get(flag.get.remote(), timeout=30))
            except ray.exceptions.RayError:  # the flag is gone: so is the run process
                value = True
            last["t"], last["v"] = time.monotonic(), value
        return bool(last["v"])

    def body() -> None:
        try:
            done: Message = run_guarded(worker_fn, task, out.put, should_stop)
        except BaseException as exc:  # noqa: BLE001 - SystemExit and the like: still end
            # with a done message
            done = TaskDone(task.key, should_stop(), f"{type(exc).__name__}: {exc}", crashed=True)
        out.put(done)

    threading.Thread(target=body, name=f"studio-search-{task.key}", daemon=True).start()
    while True:
        msg = out.get()
        yield msg
        if isinstance(msg, TaskDone):
            return


def require_ray() -> Any:
    """The ray module, or a SearchError that says how to install it."""
    try:
        import ray
    except ImportError:
        raise SearchError("executor 'ray' needs the ray package: pip install "
                          "'dash-studio[ray]' (in a checkout: pip install '.[ray]'), or use "
                          "--executor local") from None
    return ray


class RayExecutor(Executor):
    """One Ray generator task per chain; its messages stream back as each stone finishes.

    `address` None starts a private local Ray instance (`workers` CPUs, no dashboard, no
    usage stats) that `close` shuts down; `auto` or `HOST:PORT` joins a running cluster
    (`ray start --head`). A process that already called `ray.init` keeps its Ray.

    Ray's own task retries are off (`max_retries=0`): a retried Ray task would start the chain
    over from its first stone, training again stones the store already holds and rewriting
    their policy files. A dead worker instead ends its task with a crashed done message, and
    the run retries the chain (SearchConfig.retries) from its last committed stone.
    """

    def __init__(self, workers: int, should_stop: Callable[[], bool], address: str | None,
                 worker_fn: WorkerFn = run_task) -> None:
        ray = require_ray()
        self._ray, self.slots, self._should_stop, self._fn = ray, workers, should_stop, worker_fn
        self._owned = False
        if not ray.is_initialized():
            self._init(address)
        self._flag = ray.remote(num_cpus=0)(_StopFlag).remote()
        self._remote = ray.remote(num_cpus=1, max_retries=0, num_returns="streaming")(_ray_main)
        self._gens: dict[Any, str] = {}
        self._stopped = False

    def _init(self, address: str | None) -> None:
        import logging
        import os
        import signal

        ray = self._ray
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # offline: never phone home
        kwargs: dict[str, Any] = {"log_to_driver": True, "logging_level": logging.WARNING}
        if address is None:
            kwargs.update(address="local", num_cpus=self.slots, num_gpus=0,
                          include_dashboard=False, object_store_memory=_OBJECT_STORE_BYTES)
        else:
            kwargs["address"] = address
        # ray.init replaces the SIGTERM handler with sys.exit: put back the caller's (that of
        # run_foreground stops the run at a stone boundary)
        main = threading.current_thread() is threading.main_thread()
        previous = signal.getsignal(signal.SIGTERM)
        try:
            ray.init(**kwargs)
        except Exception as exc:  # noqa: BLE001 - ConnectionError, RuntimeError, ValueError
            where = "start a local Ray" if address is None else f"join Ray at {address!r}"
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise SearchError(f"cannot {where}: {first}") from None
        finally:
            if main and previous is not None:
                signal.signal(signal.SIGTERM, previous)
        self._owned = True

    def submit(self, task: Task) -> None:
        self._gens[self._remote.remote(self._fn, task, self._flag)] = task.key

    def poll(self, sink: Sink, timeout: float) -> None:
        ray = self._ray
        if self._should_stop() and not self._stopped:
            self._stopped = True
            self._flag.set.remote()
        deadline = time.monotonic() + timeout
        while self._gens:
            ready, _ = ray.wait(list(self._gens), num_returns=1,
                                timeout=max(0.0, deadline - time.monotonic()))
            if not ready:
                return
            self._take(ready[0], sink)
            deadline = time.monotonic()  # after the first, take only what is already there

    def _take(self, gen: Any, sink: Sink) -> None:
        """Deliver the next message of a task whose generator is ready."""
        ray, key = self._ray, self._gens[gen]
        try:
            msg = ray.get(next(gen))
        except StopIteration:
            del self._gens[gen]
            sink(TaskDone(key, self._stopped, "ray task ended without its done message",
                       crashed=True))
            return
        except ray.exceptions.RayError as exc:  # the worker died, or its node
            del self._gens[gen]
            text = str(exc).strip()
            sink(TaskDone(key, self._stopped, f"ray task failed: "
                       f"{text.splitlines()[0] if text else type(exc).__name__}",
                       crashed=True))
            return
        if isinstance(msg, TaskDone):
            del self._gens[gen]
        sink(msg)

    def close(self) -> None:
        ray = self._ray
        if not ray.is_initialized():
            return
        if self._gens:  # the run failed with tasks in flight: end them
            self._flag.set.remote()
            for gen in self._gens:
                try:
                    ray.cancel(gen, force=True)
                except Exception:  # noqa: BLE001 - already finished or gone
                    pass
            self._gens.clear()
        try:
            ray.kill(self._flag)
        except Exception:  # noqa: BLE001 - already gone
            pass
        if self._owned:
            ray.shutdown()
            self._owned = False
