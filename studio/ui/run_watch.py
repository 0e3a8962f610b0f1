"""The server's view of its runs folder: one thread polls every run's store and tells the tabs.

Shared by every tab of a server (two tabs see the same runs). It never writes a store:
runs are started with `studio.search.runner.start_run` as detached processes that outlive
the tab and the server; a restarted server finds them in the folder again. Thumbnails render
on one worker thread and are cached in each run folder (`studio.ui.thumbnails`).
"""

from __future__ import annotations

import re
import sqlite3
import subprocess
import threading
import time
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from studio.errors import SearchError, StudioError
from studio.search.config import SearchConfig
from studio.search.snapshot import Elite, RunSnapshot
from studio.search.store import STORE_FILE, RunStore, policy_problem
from studio.ui.actions import log
from studio.ui.thumbnails import thumb_key, thumbnail

__all__ = ["POLL_S", "RUN_NAME", "RunsListener", "RunsWatcher"]

POLL_S = 0.4
"""Poll period of the runs folder and its stores [s]."""
RUN_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
"""A run folder name the studio creates: letters, digits, `_`, `.`, `-`, at most 64."""
_THUMB_CACHE = 256


class RunsListener(Protocol):
    """What a tab implements to follow the runs (called on the watcher's threads)."""

    def runs_changed(self, runs: dict[str, RunSnapshot], changed: set[str]) -> None: ...

    def thumbnail_ready(self, key: str) -> None: ...


class RunsWatcher:
    """Polls `runs_dir/*/run.sqlite`; keeps the latest RunSnapshot of each run."""

    def __init__(self, runs_dir: str | Path, period_s: float = POLL_S) -> None:
        self.runs_dir = Path(runs_dir)
        self.period_s = period_s
        self._lock = threading.Lock()
        self._poll_lock = threading.Lock()
        self._listeners: dict[int, RunsListener] = {}
        self._snapshots: dict[str, RunSnapshot] = {}
        self._signatures: dict[str, tuple[object, ...]] = {}
        self._stores: dict[str, RunStore] = {}
        self._verified: dict[tuple[str, int, int, str], bool] = {}
        self._procs: list[subprocess.Popen[bytes]] = []
        self._thumbs: OrderedDict[str, np.ndarray] = OrderedDict()
        self._rendering: set[str] = set()
        self._failed: set[str] = set()
        self._renderer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="thumbnail")
        self._wake = threading.Event()
        self._closed = threading.Event()
        self.polls = 0
        """Polls done (tests and the benchmark read it)."""
        self.refresh_ms: list[float] = []
        """Time of each poll that found a change, the tabs' updates included [ms]."""
        self._thread = threading.Thread(target=self._loop, name="runs-watch", daemon=True)
        self._thread.start()

    # ---- listeners ------------------------------------------------------------------------
    def subscribe(self, listener: RunsListener) -> None:
        with self._lock:
            self._listeners[id(listener)] = listener
            runs = dict(self._snapshots)
        listener.runs_changed(runs, set(runs))

    def unsubscribe(self, listener: RunsListener) -> None:
        with self._lock:
            self._listeners.pop(id(listener), None)

    def snapshots(self) -> dict[str, RunSnapshot]:
        with self._lock:
            return dict(self._snapshots)

    def kick(self) -> None:
        """Poll now rather than at the next period."""
        self._wake.set()

    def close(self) -> None:
        """Stop polling (the runs themselves go on)."""
        self._closed.set()
        self._wake.set()
        self._thread.join(timeout=5)
        self._renderer.shutdown(wait=False, cancel_futures=True)
        with self._lock:
            for store in self._stores.values():
                store.close()
            self._stores.clear()
        for proc in self._procs:
            proc.poll()  # reap a child that ended; a running one goes on by itself

    # ---- polling --------------------------------------------------------------------------
    def _loop(self) -> None:
        while not self._closed.is_set():
            try:
                self.poll()
            except Exception:  # noqa: BLE001  # a bad poll must not end the thread
                log.exception("runs watcher: a poll failed")
            self._wake.wait(self.period_s)
            self._wake.clear()

    def run_dirs(self) -> dict[str, Path]:
        """Run folders in the runs folder, by name (a folder holding `run.sqlite`)."""
        if not self.runs_dir.is_dir():
            return {}
        return {p.parent.name: p.parent for p in sorted(self.runs_dir.glob(f"*/{STORE_FILE}"))}

    def poll(self) -> set[str]:
        """Read every run whose store changed; tell the listeners. Returns the changed names.
        Safe to call from any thread (one poll at a time)."""
        with self._poll_lock:
            return self._poll()

    def _poll(self) -> set[str]:
        t0 = time.perf_counter()
        self._procs = [p for p in self._procs if p.poll() is None]
        dirs = self.run_dirs()
        changed: set[str] = set()
        for name in set(self._snapshots) - set(dirs):
            changed.add(name)
        for name, folder in dirs.items():
            snap = self._read(name, folder)
            if snap is not None:
                changed.add(name)
                with self._lock:
                    self._snapshots[name] = snap
        with self._lock:
            for name in set(self._snapshots) - set(dirs):
                del self._snapshots[name]
                self._signatures.pop(name, None)
                store = self._stores.pop(name, None)
                if store is not None:
                    store.close()
            self.polls += 1
            runs, listeners = dict(self._snapshots), list(self._listeners.values())
        if changed:
            for listener in listeners:
                try:
                    listener.runs_changed(runs, changed)
                except Exception:  # noqa: BLE001  # one tab's failure spares the rest
                    log.exception("runs watcher: a tab failed to update")
            self.refresh_ms.append((time.perf_counter() - t0) * 1e3)
        return changed

    def _read(self, name: str, folder: Path) -> RunSnapshot | None:
        """A new snapshot when the run's store changed since the last poll, else None."""
        try:
            store = self._stores.get(name)
            if store is None:
                store = self._stores[name] = RunStore.open(folder, readonly=True)
            signature = store.signature()
            if signature == self._signatures.get(name):
                return None
            snap = store.snapshot(name)
            snap = replace(snap, verified=frozenset(
                e.id for e in snap.elites if self._policy_ok(folder / e.policy, e.policy_sha256)))
            self._signatures[name] = signature
            return snap
        except (sqlite3.Error, StudioError, OSError, ValueError) as exc:
            store = self._stores.pop(name, None)
            if store is not None:
                store.close()
            signature = ("unreadable", str(exc))
            if self._signatures.get(name) == signature:
                return None
            self._signatures[name] = signature
            return RunSnapshot(name, folder, "unreadable", reason=str(exc))

    def _policy_ok(self, path: Path, sha: str) -> bool:
        """`policy_problem(path, sha)` is None, checked again only when the file changes
        (cached by path, mtime and size)."""
        try:
            st = path.stat()
        except OSError:
            return False
        key = (str(path), st.st_mtime_ns, st.st_size, sha)
        if key not in self._verified:
            self._verified[key] = policy_problem(path, sha) is None
        return self._verified[key]

    # ---- runs -----------------------------------------------------------------------------
    def run_dir(self, name: str) -> Path:
        if not RUN_NAME.match(name):
            raise SearchError(f"run name {name!r} is not allowed; use 1-64 letters, digits, "
                              f"'_', '.' or '-', starting with a letter or digit")
        return self.runs_dir / name

    def launch(self, name: str, config: SearchConfig) -> subprocess.Popen[bytes]:
        """Start a new run `name` in a detached process (refused if the name is taken)."""
        from studio.search.runner import START_WAIT_S, start_run

        folder = self.run_dir(name)
        if (folder / STORE_FILE).exists():
            raise SearchError(f"a run named {name!r} exists already in {str(self.runs_dir)!r}; "
                              f"choose another name")
        proc = start_run(folder, config, wait_s=START_WAIT_S)  # a refused start: one line
        self._procs.append(proc)
        self.kick()
        return proc

    def resume(self, name: str) -> subprocess.Popen[bytes]:
        """Continue a stopped or failed run in a detached process."""
        from studio.search.runner import START_WAIT_S, start_run

        proc = start_run(self.run_dir(name), resume=True, wait_s=START_WAIT_S)
        self._procs.append(proc)
        self.kick()
        return proc

    def stop(self, name: str) -> bool:
        """Ask run `name` to stop at its next stone boundary (SIGTERM); whether it ran."""
        from studio.search.runner import stop_run

        sent = stop_run(self.run_dir(name))
        self.kick()
        return sent

    # ---- thumbnails -----------------------------------------------------------------------
    def thumbnail(self, run_dir: Path, elite: Elite,
                  seed: Elite | None = None) -> np.ndarray | None:
        """The elite's thumbnail (with `seed`'s outline over it) if it is cached (memory or
        run folder); else None, and it is rendered on the thumbnail thread, after which
        listeners get `thumbnail_ready(key)` (`thumbnails.thumb_key`)."""
        seed_params = None if seed is None else seed.parameters
        key = thumb_key(elite.parameters, seed_params)
        with self._lock:
            image = self._thumbs.get(key)
            if image is not None:
                self._thumbs.move_to_end(key)
                return image
            if key in self._rendering or key in self._failed:
                return None
            self._rendering.add(key)
        path = run_dir / "thumbnails" / f"{key}.png"
        if path.is_file():
            image = self._load(run_dir, elite, key, seed_params)
            if image is not None:
                return image
        self._renderer.submit(self._render, run_dir, elite, key, seed_params)
        return None

    def _load(self, run_dir: Path, elite: Elite, key: str,
              seed: dict[str, Any] | None = None) -> np.ndarray | None:
        try:
            image = thumbnail(run_dir, elite.parameters, elite.name, seed)
        except (StudioError, OSError) as exc:
            log.warning("thumbnail of design #%s: %s", elite.id, exc)
            image = None
        with self._lock:
            self._rendering.discard(key)
            if image is None:
                self._failed.add(key)  # drawn as a placeholder, not tried again
            else:
                self._thumbs[key] = image
                while len(self._thumbs) > _THUMB_CACHE:
                    self._thumbs.popitem(last=False)
        return image

    def _render(self, run_dir: Path, elite: Elite, key: str,
                seed: dict[str, Any] | None = None) -> None:
        if self._closed.is_set():
            return
        if self._load(run_dir, elite, key, seed) is None:
            return
        with self._lock:
            listeners = list(self._listeners.values())
        for listener in listeners:
            try:
                listener.thumbnail_ready(key)
            except Exception:  # noqa: BLE001
                log.exception("runs watcher: a tab failed to show a thumbnail")
