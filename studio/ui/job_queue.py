"""A server-wide queue for heavy jobs (evaluations): at most `slots` run at once.

Each tab's evaluation starts a ~500 MB child process that keeps a core busy; three at once
each ran 4x slower. Jobs wait in order; a waiting job is told its place whenever it changes
(`on_wait(place, waiting)`, place 1 runs next), and a job of a closed tab is cancelled.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable

from studio.ui.actions import log

__all__ = ["Job", "JobQueue", "default_slots", "ordinal"]


def default_slots() -> int:
    """One job per core (os.cpu_count), at least 1."""
    return max(1, os.cpu_count() or 1)


def ordinal(n: int) -> str:
    """1st, 2nd, 3rd, 4th, ..., 11th, 12th, 13th, ..., 21st."""
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


class Job:
    """One submitted job; `state` is queued, running, done or cancelled."""

    def __init__(self, run: Callable[[], None], on_wait: Callable[[int, int], None]) -> None:
        self.run = run
        self.on_wait = on_wait
        self.state = "queued"


class JobQueue:
    """Runs submitted jobs on their own threads, at most `slots` at once, in order."""

    def __init__(self, slots: int | None = None) -> None:
        self.slots = default_slots() if slots is None else int(slots)
        if self.slots < 1:
            raise ValueError(f"a job queue needs at least 1 slot, got {slots}")
        self._lock = threading.Lock()
        self._waiting: list[Job] = []
        self._running: set[Job] = set()

    def submit(self, run: Callable[[], None],
               on_wait: Callable[[int, int], None] = lambda place, waiting: None) -> Job:
        """Queue `run()`; `on_wait(place, waiting)` is called (on some thread) while it waits."""
        job = Job(run, on_wait)
        with self._lock:
            self._waiting.append(job)
        self._dispatch()
        return job

    def cancel(self, job: Job) -> bool:
        """Take a waiting job off the queue (a running one goes on); whether it was waiting."""
        with self._lock:
            if job not in self._waiting:
                return False
            self._waiting.remove(job)
            job.state = "cancelled"
        self._dispatch()
        return True

    def status(self) -> tuple[int, int]:
        """(running, waiting) now."""
        with self._lock:
            return len(self._running), len(self._waiting)

    def _dispatch(self) -> None:
        with self._lock:
            started = []
            while self._waiting and len(self._running) < self.slots:
                job = self._waiting.pop(0)
                job.state = "running"
                self._running.add(job)
                started.append(job)
            places = [(job, k, len(self._waiting)) for k, job in
                      enumerate(self._waiting, start=1)]
        for job in started:
            threading.Thread(target=self._run, args=(job,), name="queued-job",
                             daemon=True).start()
        for job, place, waiting in places:
            try:
                job.on_wait(place, waiting)
            except Exception:  # noqa: BLE001  # one tab's failure spares the queue
                log.exception("job queue: a waiting job's on_wait failed")

    def _run(self, job: Job) -> None:
        try:
            job.run()
        except Exception:  # noqa: BLE001  # the slot must come back
            log.exception("job queue: a job failed")
        finally:
            with self._lock:
                self._running.discard(job)
                job.state = "done"
            self._dispatch()
