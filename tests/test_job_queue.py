"""The server-wide evaluation queue: at most `slots` run at once, waiting tabs see their
place, a closed tab's queued job leaves the queue."""

from __future__ import annotations

import queue as queue_mod
import threading
import time

import pytest

from studio.ui.job_queue import JobQueue, default_slots, ordinal


def wait_for(predicate, timeout: float = 20.0) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.02)


def test_ordinal_and_default_slots():
    assert [ordinal(n) for n in (1, 2, 3, 4, 11, 12, 13, 21, 22, 101, 111)] == [
        "1st", "2nd", "3rd", "4th", "11th", "12th", "13th", "21st", "22nd", "101st", "111th"]
    assert default_slots() >= 1
    with pytest.raises(ValueError):
        JobQueue(0)


def test_at_most_slots_run_and_the_rest_wait_in_order():
    jobs = JobQueue(2)
    lock, running, most, order = threading.Lock(), [0], [0], []
    gates = [threading.Event() for _ in range(5)]

    def job(k):
        def run():
            with lock:
                running[0] += 1
                most[0] = max(most[0], running[0])
                order.append(k)
            gates[k].wait(10)
            with lock:
                running[0] -= 1
        return run

    handles = [jobs.submit(job(k)) for k in range(5)]
    wait_for(lambda: jobs.status() == (2, 3) and len(order) == 2)
    assert sorted(order) == [0, 1]
    for k in range(3):  # each job that ends lets the next waiting one start, in order
        gates[k].set()
        wait_for(lambda k=k: len(order) == k + 3)
        assert order[-1] == k + 2
    for gate in gates:
        gate.set()
    wait_for(lambda: all(h.state == "done" for h in handles))
    assert most[0] == 2


def test_waiting_jobs_see_their_place_and_a_cancelled_one_leaves():
    jobs = JobQueue(1)
    gate = threading.Event()
    places: dict[str, list[tuple[int, int]]] = {"b": [], "c": [], "d": []}
    ran = []
    a = jobs.submit(lambda: gate.wait(10))
    b = jobs.submit(lambda: ran.append("b"), lambda p, n: places["b"].append((p, n)))
    c = jobs.submit(lambda: ran.append("c"), lambda p, n: places["c"].append((p, n)))
    d = jobs.submit(lambda: ran.append("d"), lambda p, n: places["d"].append((p, n)))
    assert places["d"][-1] == (3, 3) and places["c"][-1] == (2, 3)
    assert jobs.cancel(b) and b.state == "cancelled"
    assert places["c"][-1] == (1, 2) and places["d"][-1] == (2, 2)
    assert not jobs.cancel(a)  # running: it goes on
    gate.set()
    wait_for(lambda: d.state == "done" and c.state == "done")
    assert ran == ["c", "d"]


def test_a_failing_job_or_callback_frees_its_slot():
    jobs = JobQueue(1)
    jobs.submit(lambda: 1 / 0)

    def bad_wait(p, n):
        raise RuntimeError("tab gone")

    later = jobs.submit(lambda: None, bad_wait)
    wait_for(lambda: later.state == "done")


# ---- the evaluate panel on the queue --------------------------------------------------------
class _FakeProcess:
    """Stands in for the evaluation child: reports progress, then waits to be released."""

    def __init__(self, target, args, daemon):
        self._out = args[-1]
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.gate = threading.Event()
        self.terminated = False

    def _run(self):
        self._out.put(("progress", (0.5, "50 %, about 1 s left")))
        self.gate.wait(20)
        if not self.terminated:
            self._out.put(("done", {"curve": [{"force": 0.0, "success": 1.0},
                                              {"force": 1.0, "success": 0.0}],
                                    "per_object": {"board": 50.0}, "auc": 50.0,
                                    "success_at_zero": 1.0, "episodes": 4,
                                    "metric_version": "fake"}))

    def start(self):
        self._thread.start()

    def is_alive(self):
        return self._thread.is_alive()

    def terminate(self):
        self.terminated = True
        self.gate.set()

    def join(self, timeout=None):
        self._thread.join(timeout)


class _FakeContext:
    def __init__(self):
        self.procs: list[_FakeProcess] = []

    def Queue(self):  # multiprocessing's spelling
        return queue_mod.Queue()

    def Process(self, target, args, daemon):
        proc = _FakeProcess(target, args, daemon)
        self.procs.append(proc)
        return proc


def test_evaluate_panels_share_the_queue_show_their_place_and_leave_it_on_close(tmp_path):
    import msgspec
    import viser
    from websockets.sync.client import connect

    from studio.design import PRESETS
    from studio.ui.app import Studio
    from studio.ui.evaluate_panel import EvaluatePanel

    studio = Studio(port=0, physics=False, runs_dir=None, eval_slots=1)
    ctx = _FakeContext()
    camera = {"type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0),
              "position": (0.0, 0.0, 1.0), "fov": 1.0, "near": 0.01, "far": 100.0,
              "image_height": 600, "image_width": 800, "look_at": (0.0, 0.0, 0.0),
              "up_direction": (0.0, 0.0, 1.0)}
    conns = []
    try:
        for _ in range(3):
            conn = connect(f"ws://127.0.0.1:{studio.port}",
                           subprotocols=[f"viser-v{viser.__version__}"], open_timeout=10)
            conn.send(msgspec.msgpack.encode(camera))
            conns.append(conn)
        wait_for(lambda: len(studio.sessions) == 3)
        panels = []
        for s in studio.sessions.values():
            panel = EvaluatePanel(s.client, lambda: PRESETS["v5"], None, jobs=studio.jobs)
            panel._ctx = ctx  # type: ignore[assignment]
            panels.append(panel)
        first, second, third = panels
        for p in panels:
            p.start()
        wait_for(lambda: len(ctx.procs) == 1)
        wait_for(lambda: "Evaluating" in first.result.content)
        assert second.result.content.startswith("queued: 1st of 2")
        assert third.result.content.startswith("queued: 2nd of 2")
        assert second.button.disabled and len(ctx.procs) == 1  # one slot: one process
        second.close()  # its tab closed: it leaves the queue
        wait_for(lambda: third.result.content.startswith("queued: 1st of 1"))
        ctx.procs[0].gate.set()
        wait_for(lambda: "M = 50.0 %" in first.result.content)
        assert not first.button.disabled
        wait_for(lambda: len(ctx.procs) == 2 and "Evaluating" in third.result.content)
        third.close()  # running: its process ends
        assert ctx.procs[1].terminated
        wait_for(lambda: studio.jobs.status() == (0, 0))
        assert len(ctx.procs) == 2  # the closed tab's job never ran
    finally:
        for conn in conns:
            conn.close()
        studio.stop()
