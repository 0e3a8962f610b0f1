"""Background runs: a run is its own process and outlives whatever started it.

`start_run(DIR, config)` creates the run folder in the caller (so a bad config fails there,
at once) and spawns `python -m studio.cli search --run-dir DIR --resume` in a new session,
its output appended to `DIR/run.log`. `stop_run(DIR)` sends it SIGTERM: it stops at a stone
boundary and marks the run stopped. `run_foreground` is what that process (and
`studio search` in a terminal) runs: SIGTERM and SIGINT set the stop flag.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import FrameType
from typing import Any

from studio.errors import SearchError
from studio.progress import ProgressFn
from studio.search.algorithm import run_search
from studio.search.config import SearchConfig
from studio.search.executors.ray_engine import require_ray
from studio.search.lock import is_running
from studio.search.store import RunStore

__all__ = ["LOG_FILE", "run_foreground", "start_run", "stop_run"]

LOG_FILE = "run.log"


START_WAIT_S = 300.0
"""How long a background start waits for its process to hold the run lock [s]."""


def start_run(run_dir: str | Path, config: SearchConfig | None = None, *, resume: bool = False,
              executor: str | None = None, workers: int | None = None,
              address: str | None = None, wait_s: float = 0.0) -> subprocess.Popen[bytes]:
    """Start (or resume) a run in a detached process; returns it (its pid is `.pid`).

    With `wait_s`, wait up to that long until the process holds the run's lock (or has
    ended): a process that was refused (another one runs the folder) or failed to start is a
    SearchError with its error line, not a pid.
    """
    from studio.search.pool import create_run

    folder = Path(run_dir)
    if resume:
        RunStore.open(folder).close()
        if is_running(folder):
            raise SearchError(f"run {str(folder)!r} is already running")
    _check_executor(folder, config, resume, executor)  # here, not in the detached run's log
    if not resume:
        create_run(folder, config or SearchConfig()).close()
    cmd = [sys.executable, "-m", "studio.cli", "search", "--run-dir", str(folder), "--resume"]
    for flag, value in (("--executor", executor), ("--workers", workers),
                        ("--address", address)):
        if value is not None:
            cmd += [flag, str(value)]
    root = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [root, *filter(None, [os.environ.get("PYTHONPATH")])])}
    with open(folder / LOG_FILE, "ab") as log:
        offset = log.tell()
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                env=env, start_new_session=True, close_fds=True)
    if wait_s > 0:
        _wait_started(folder, proc, offset, wait_s)
    return proc


def _wait_started(folder: Path, proc: subprocess.Popen[bytes], offset: int,
                  wait_s: float) -> None:
    """Return once `proc` holds the run (it recorded its pid under the lock) or ended well;
    raise its error line if it ended without; return after `wait_s` while it still starts."""
    deadline = time.monotonic() + wait_s
    while True:
        rc = proc.poll()
        if _holds_run(folder, proc.pid):
            return
        if rc is not None:
            if rc == 0:
                return
            raise SearchError(_log_error(folder / LOG_FILE, offset) or
                              f"run {str(folder)!r} did not start: its process exited with "
                              f"status {rc}; see {str(folder / LOG_FILE)!r}")
        if time.monotonic() > deadline:
            return
        time.sleep(0.1)


def _holds_run(folder: Path, pid: int) -> bool:
    if not is_running(folder):
        return False
    try:
        with RunStore.open(folder) as store:
            return bool(store.meta("pid") == pid)
    except Exception:  # noqa: BLE001 - a store being written is read again next time
        return False


def _log_error(log: Path, offset: int) -> str | None:
    """The last `studio search: error: ...` line written to the log after `offset`."""
    prefix = "studio search: error: "
    try:
        with open(log, "rb") as fh:
            fh.seek(offset)
            text = fh.read(1 << 20).decode("utf-8", "replace")
    except OSError:
        return None
    lines = [ln[len(prefix):] for ln in text.splitlines() if ln.startswith(prefix)]
    return lines[-1] if lines else None


def stop_run(run_dir: str | Path, wait_s: float = 0.0) -> bool:
    """SIGTERM the process running `run_dir`; with `wait_s`, wait that long for it to end.

    Returns whether a running process was signalled.
    """
    folder = Path(run_dir)
    with RunStore.open(folder) as store:
        pid = store.meta("pid")
    if not is_running(folder) or not isinstance(pid, int):
        return False
    try:
        os.kill(pid, signal.SIGTERM)
    except ProcessLookupError:
        return False
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and is_running(folder):
        time.sleep(0.2)
    return True


def run_foreground(run_dir: str | Path, config: SearchConfig | None = None, *,
                   resume: bool = False,
                   progress_fn: ProgressFn | None = None,
                   **overrides: Any) -> dict[str, Any]:
    """Run the search in this process until it finishes or SIGTERM / SIGINT stop it."""
    _check_executor(Path(run_dir), config, resume, overrides.get("executor"))
    stop = {"flag": False}

    def _stop(signum: int, frame: FrameType | None) -> None:
        stop["flag"] = True

    previous = {s: signal.signal(s, _stop) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        return run_search(run_dir, config, resume=resume, progress_fn=progress_fn,
                          should_stop=lambda: stop["flag"], **overrides)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _check_executor(folder: Path, config: SearchConfig | None, resume: bool,
                    executor: str | None) -> None:
    """Refuse, before any run folder is made, an executor this machine cannot start."""
    if executor is None:
        if resume:
            with RunStore.open(folder) as store:
                executor = (store.meta("config") or {}).get("executor")
        else:
            executor = (config or SearchConfig()).executor
    if executor == "ray":
        require_ray()
