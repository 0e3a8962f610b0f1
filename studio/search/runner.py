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


def start_run(run_dir: str | Path, config: SearchConfig | None = None, *, resume: bool = False,
              executor: str | None = None, workers: int | None = None,
              address: str | None = None) -> subprocess.Popen[bytes]:
    """Start (or resume) a run in a detached process; returns it (its pid is `.pid`)."""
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
        return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                env=env, start_new_session=True, close_fds=True)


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
