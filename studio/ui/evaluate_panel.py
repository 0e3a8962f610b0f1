"""Evaluate the editor's design on the full metric in a background process; plot S(F)."""

from __future__ import annotations

import multiprocessing as mp
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import viser
from viser import uplot

from studio.design import HandDesign
from studio.ui.policy_menu import RunsSource, policy_choices

__all__ = ["EvaluatePanel", "run_evaluation"]

GOALS = ("2", "4", "8")


def run_evaluation(design_json: dict[str, Any], policy_ref: str, goals: int,
                   out: Any) -> None:
    """Child process: the metric of one design; progress and the result go to `out`."""
    from studio.design import HandDesign
    from studio.errors import StudioError
    from studio.policies.factory import make_policy
    from studio.progress import Progress
    from studio.task.env import Task
    from studio.task.metric import evaluate

    try:
        design = HandDesign.from_json(design_json)
        task = Task.for_design(design)
        policy = make_policy(policy_ref, task)
        last = [0.0]

        def progress(p: Progress) -> None:
            now = time.monotonic()
            if now - last[0] > 0.25 or p.done == p.total:
                last[0] = now
                out.put(("progress", p.fraction))

        result = evaluate(task, policy, goals=goals, progress_fn=progress)
        out.put(("done", result.to_json()))
    except StudioError as exc:
        out.put(("error", str(exc)))


class EvaluatePanel:
    """A button that scores the current design without blocking the tab; its S(F) plot."""

    _ctx = mp.get_context("spawn")

    def __init__(self, client: viser.ClientHandle, design: Callable[[], HandDesign],
                 runs: RunsSource | None = None) -> None:
        self._client = client
        self._runs = runs
        self._design = design
        self._proc: Any = None
        self._lock = threading.Lock()
        self.last: dict[str, Any] | None = None
        gui = client.gui
        with gui.add_folder("Evaluate (AUC of S(F))", order=503):
            start = design()
            self._choices = policy_choices(start, runs)
            self.policy_menu = gui.add_dropdown("eval policy", tuple(self._choices),
                                                initial_value=next(iter(self._choices)))
            self.goals = gui.add_dropdown("goals per level", GOALS, initial_value="8")
            self.button = gui.add_button("evaluate design", icon=viser.Icon.CHART_LINE)
            self.progress = gui.add_progress_bar(0.0, visible=False)
            self.result = gui.add_markdown("18 instances x 11 forces (0-1 N), background "
                                           "process; the tab stays live.")
            self.plot = gui.add_uplot(
                data=(np.linspace(0, 1, 11), np.zeros(11)),
                series=(uplot.Series(label="F [N]"),
                        uplot.Series(label="S(F)", stroke="#3c6eb4", width=2)),
                scales={"x": uplot.Scale(time=False, range=(0.0, 1.0)),
                        "y": uplot.Scale(range=(0.0, 1.0))},
                title="success rate vs external force", aspect=1.6, visible=False)
        self.button.on_click(lambda _: self.start())

    def design_changed(self, design: HandDesign) -> None:
        self._choices = policy_choices(design, self._runs)
        self.policy_menu.options = tuple(self._choices)

    def start(self) -> None:
        with self._lock:
            if self._proc is not None and self._proc.is_alive():
                return
            q = self._ctx.Queue()
            design = self._design()
            ref = self._choices[self.policy_menu.value]
            self._proc = self._ctx.Process(
                target=run_evaluation, args=(design.to_json(), ref, int(self.goals.value), q),
                daemon=True)
            self._proc.start()
        self.button.disabled = True
        self.progress.visible = True
        self.progress.value = 0.0  # type: ignore[misc]  # viser types it read-only
        self.result.content = f"Evaluating **{design.name}** with {self.policy_menu.value}..."
        threading.Thread(target=self._watch, args=(q, self._proc, design.name),
                         daemon=True).start()

    def _watch(self, q: Any, proc: Any, name: str) -> None:
        t0 = time.perf_counter()
        while True:
            try:
                kind, payload = q.get(timeout=0.5)
            except queue.Empty:
                if not proc.is_alive():
                    self.result.content = "**Evaluation stopped** (the process ended)."
                    break
                continue
            if kind == "progress":
                self.progress.value = 100.0 * float(payload)  # type: ignore[misc]
                continue
            if kind == "error":
                self.result.content = f"**Cannot evaluate:** {payload}"
            else:
                self.show(payload, name, time.perf_counter() - t0)
            break
        self.button.disabled = False
        self.progress.visible = False

    def show(self, doc: dict[str, Any], name: str, wall_s: float) -> None:
        self.last = doc
        forces = np.array([c["force"] for c in doc["curve"]])
        success = np.array([c["success"] for c in doc["curve"]])
        self.plot.data = (forces, success)
        self.plot.visible = True
        objects = " · ".join(f"{k} {v:.1f}" for k, v in doc["per_object"].items())
        se = f" ± {doc['auc_se']:.1f}" if doc.get("auc_se") is not None else ""
        self.result.content = (
            f"**{name}: M = {doc['auc']:.1f}{se} %**, S(0) = {doc['success_at_zero']:.2f}, "
            f"{doc['episodes']} episodes in {wall_s:.0f} s.\n\nPer object M [%]: {objects}\n\n"
            f"`{doc['metric_version']}`")

    def close(self) -> None:
        with self._lock:
            if self._proc is not None and self._proc.is_alive():
                self._proc.terminate()
