"""The evaluate panel and the policy menus without a browser: results marked stale after an
edit, the time left as the child says it, and a loaded elite's own policy offered first (a
viser server stands in for a tab: it has the same `gui`)."""

from __future__ import annotations

import dataclasses
import queue
import threading
import time

import pytest
import viser
from conftest import wait_for

from studio.design import PRESETS
from studio.ui.evaluate_panel import EvaluatePanel
from studio.ui.job_queue import JobQueue
from studio.ui.policy_menu import policy_choices

V5 = PRESETS["v5"]
EDITED = dataclasses.replace(V5, palm_width=90.0)
DOC = {"curve": [{"force": 0.0, "success": 1.0}, {"force": 1.0, "success": 0.0}],
       "per_object": {"board": 50.0}, "auc": 50.0, "auc_se": 1.5, "success_at_zero": 1.0,
       "episodes": 4, "metric_version": "grasp-v2:test"}


@pytest.fixture(scope="module")
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


class _Editor:
    """The editor's current design, as the panel reads it."""

    def __init__(self) -> None:
        self.design = V5

    def __call__(self):
        return self.design


def test_results_are_marked_stale_after_an_edit_and_fresh_after_undo(server):
    editor = _Editor()
    panel = EvaluatePanel(server, editor, None, jobs=JobQueue(1))  # type: ignore[arg-type]
    panel.show(DOC, V5, 3.0)
    assert not panel.stale and panel.result.content.startswith("**v5: M = 50.0 ± 1.5 %**")
    editor.design = EDITED
    panel.design_changed(EDITED)
    assert panel.stale
    assert panel.result.content.startswith("**Stale:** measured on v5 before the design "
                                           "changed; evaluate again")
    assert "M = 50.0" in panel.result.content and "stale" in panel.plot.title
    editor.design = V5  # undo: the results are the editor's design's again
    panel.design_changed(V5)
    assert not panel.stale and panel.result.content.startswith("**v5: M = 50.0")
    assert "stale" not in panel.plot.title


class _Process:
    """Stands in for the evaluation child: a quarter done, then the result when released."""

    def __init__(self, target, args, daemon):
        self._out, self.gate = args[-1], threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        time.sleep(0.2)  # the child's work: the ETA is reckoned from it
        self._out.put(("progress", (0.25, "25 %, about 5 s left")))
        self.gate.wait(20)
        self._out.put(("done", DOC))

    def start(self):
        self._thread.start()

    def is_alive(self):
        return self._thread.is_alive()

    def terminate(self):
        self.gate.set()

    def join(self, timeout=None):
        self._thread.join(timeout)


class _Context:
    def __init__(self):
        self.procs: list[_Process] = []

    def Queue(self):  # multiprocessing's spelling
        return queue.Queue()

    def Process(self, target, args, daemon):
        self.procs.append(_Process(target, args, daemon))
        return self.procs[-1]


def test_progress_shows_an_eta_and_a_result_for_an_edited_design_arrives_stale(server):
    editor = _Editor()
    panel = EvaluatePanel(server, editor, None, jobs=JobQueue(1))  # type: ignore[arg-type]
    ctx = _Context()
    panel._ctx = ctx  # type: ignore[assignment]
    panel.start()
    wait_for(lambda: "Evaluating" in panel.result.content)
    assert panel.result.content.endswith(": estimating the time left.")  # no rate yet
    wait_for(lambda: "s left." in panel.result.content)
    assert "Evaluating **v5** with" in panel.result.content
    assert ": 25 %, about 5 s left." in panel.result.content  # the child's words
    editor.design = EDITED  # edited while it runs: the progress line stays
    panel.design_changed(EDITED)
    assert "left." in panel.result.content
    ctx.procs[0].gate.set()
    wait_for(lambda: "M = 50.0" in panel.result.content)
    assert panel.stale and panel.result.content.startswith("**Stale:** measured on v5")


def test_a_loaded_elites_own_policy_comes_first_while_the_design_is_unchanged(server, tmp_path):
    from studio.ui.policy_menu import OwnPolicy

    own = OwnPolicy(V5, "own policy of design #7 (run r1)", str(tmp_path / "p.pt"))
    assert next(iter(policy_choices(V5, None, own))) == own.label
    assert own.label not in policy_choices(EDITED, None, own)
    editor = _Editor()
    panel = EvaluatePanel(server, editor, None, jobs=JobQueue(1))  # type: ignore[arg-type]
    assert panel.policy_menu.value != own.label
    panel.offer_own(own)
    assert panel.policy_menu.options[0] == own.label and panel.policy_menu.value == own.label
    editor.design = EDITED
    panel.design_changed(EDITED)
    assert own.label not in panel.policy_menu.options
    assert panel.policy_menu.value == panel.policy_menu.options[0]
