"""A coalescing background worker: only the newest request is built; callbacks never block."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Generic, TypeVar

__all__ = ["LatestWorker"]

T = TypeVar("T")


class LatestWorker(Generic[T]):
    """Runs `job(item, requested_at)` on its own thread for the latest submitted item.

    A slider dragged across twenty values while one rebuild runs triggers one more rebuild,
    of the last value, not twenty.
    """

    def __init__(self, job: Callable[[T, float], None], name: str, delay: float = 0.0) -> None:
        """`delay` [s]: wait until submissions pause this long before starting (debounce)."""
        self._job = job
        self._delay = delay
        self._cond = threading.Condition()
        self._pending: tuple[T, float] | None = None
        self._busy = False
        self._closed = False
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, item: T) -> None:
        with self._cond:
            self._pending = (item, time.perf_counter())
            self._cond.notify()

    def idle(self, timeout: float = 10.0) -> bool:
        """Wait until nothing is pending or running (for tests and benchmarks)."""
        end = time.monotonic() + timeout
        with self._cond:
            while self._pending is not None or self._busy:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
        return True

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def _loop(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                assert self._pending is not None
                while self._delay > 0 and not self._closed:
                    assert self._pending is not None
                    quiet = time.perf_counter() - self._pending[1]
                    if quiet >= self._delay:
                        break
                    self._cond.wait(self._delay - quiet)
                if self._closed or self._pending is None:
                    return
                item, t0 = self._pending
                self._pending = None
                self._busy = True
            try:
                self._job(item, t0)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()
