"""Evaluate the editor's design on the full metric, at a task level (grasp, poses), in a
background process; plot S(F), and at level poses list M per goal pose."""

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
from studio.task.definition import FORCE_LEVELS, FORCE_MAX_N
from studio.ui.actions import guarded
from studio.ui.job_queue import Job, JobQueue, ordinal
from studio.ui.layout import panel_order
from studio.ui.level_menu import LevelMenu
from studio.ui.markup import md_escape
from studio.ui.policy_menu import OwnPolicy, RunsSource, policy_choices, update_menu

__all__ = ["EvaluatePanel", "pose_table", "run_evaluation"]

GOALS = ("2", "4", "8", "16", "32")
POSE_GOALS = ("4", "8", "16", "32")
"""Goals per level at level poses with every pose: a multiple of 4, so that each instance
has a goal of each pose (they cycle with the goal index) and every pose gets its score."""
_PLOT_TITLE = "success rate vs external force"


def pose_table(per_pose: dict[str, dict[str, Any]]) -> str:
    """The per-pose scores of an evaluation (`Evaluation.per_pose`) as a markdown table:
    pose, M +- SE [%], S(0), episodes; "" when there are none."""
    from studio.task.poses import POSE_LABELS

    if not per_pose:
        return ""
    rows = ["| goal pose | M [%] | S(0) | episodes |", "|---|---|---|---|"]
    for name, row in per_pose.items():
        se = f" ± {row['auc_se']:.1f}" if row.get("auc_se") is not None else ""
        rows.append(f"| {POSE_LABELS.get(name, name)} | {row['auc']:.1f}{se} | "
                    f"{row['success_at_zero']:.2f} | {row['episodes']} |")
    return "\n".join(rows)


def run_evaluation(design_json: dict[str, Any], policy_ref: str, goals: int,
                   level: str, pose: str | None, out: Any) -> None:
    """Child process: the metric of one design at task level `level` (and goal pose `pose`,
    None: all four); progress and the result go to `out`."""
    from studio.design import HandDesign
    from studio.errors import StudioError
    from studio.policies.factory import make_policy
    from studio.policies.place import task_for
    from studio.progress import Progress
    from studio.task.definition import TaskConfig
    from studio.task.metric import evaluate
    from studio.ui.eta import CountedPolicy, Eta, plan

    try:
        design = HandDesign.from_json(design_json)
        task = task_for(design, TaskConfig(level=level, pose=pose))
        policy = CountedPolicy(make_policy(policy_ref, task))  # its steps: the work done
        eta = Eta(plan(task, policy, goals))
        last = [0.0]

        def progress(p: Progress) -> None:
            now = time.monotonic()
            if now - last[0] > 0.25:
                last[0] = now
                out.put(("progress", (eta.fraction(policy.steps), eta.text(policy.steps))))

        result = evaluate(task, policy, goals=goals, progress_fn=progress)  # type: ignore[arg-type]
        out.put(("done", result.to_json()))
    except StudioError as exc:
        out.put(("error", str(exc)))
    except Exception as exc:  # noqa: BLE001  # one line to the tab, the traceback to stderr
        import traceback

        from studio.ui.actions import error_line

        traceback.print_exc()
        out.put(("error", error_line(exc)))


_SHARED: list[JobQueue] = []
_SHARED_LOCK = threading.Lock()


def _shared_queue() -> JobQueue:
    with _SHARED_LOCK:
        if not _SHARED:
            _SHARED.append(JobQueue())
        return _SHARED[0]


class EvaluatePanel:
    """A button that scores the current design without blocking the tab; its S(F) plot."""

    _ctx = mp.get_context("spawn")

    def __init__(self, client: viser.ClientHandle, design: Callable[[], HandDesign],
                 runs: RunsSource | None = None, jobs: JobQueue | None = None) -> None:
        """`jobs`: the server's evaluation queue (None: one shared by every panel of this
        process, one slot per core)."""
        self._client = client
        self._jobs = jobs if jobs is not None else _shared_queue()
        self._job: Job | None = None
        self._closed = False
        self._runs = runs
        self._design = design
        self._proc: Any = None
        self._lock = threading.RLock()
        self.last: dict[str, Any] | None = None
        self.own: OwnPolicy | None = None
        """The policy the editor's design was loaded with (see `offer_own`)."""
        self._shown: tuple[HandDesign, str] | None = None
        """The design the results on show were measured on, and their text."""
        self._report_on_show = False
        """Whether the result text is the report (not a queued, running or error line)."""
        self.stale = False
        """Whether the results on show are of another design than the editor's."""
        gui = client.gui
        with gui.add_folder("Evaluate (AUC of S(F))",
                            order=panel_order("Evaluate (AUC of S(F))")):
            start = design()
            self.level = LevelMenu(gui, guarded(client, "Level not changed",
                                                self._level_changed), prefix="eval ")
            self._choices = policy_choices(start, runs)
            self.policy_menu = gui.add_dropdown("eval policy", tuple(self._choices),
                                                initial_value=next(iter(self._choices)))
            self.goals = gui.add_dropdown("goals per level", GOALS, initial_value="8",
                                          hint="episodes per instance and force; at level "
                                               "poses with every pose a multiple of 4")
            self.button = gui.add_button("evaluate design", icon=viser.Icon.CHART_LINE)
            self.progress = gui.add_progress_bar(0.0, visible=False)
            self.result = gui.add_markdown(
                f"18 instances x {FORCE_LEVELS} forces (0-{FORCE_MAX_N:g} N), background "
                "process; the tab stays live.")
            self.plot = gui.add_uplot(
                data=(np.linspace(0, FORCE_MAX_N, FORCE_LEVELS), np.zeros(FORCE_LEVELS)),
                series=(uplot.Series(label="F [N]"),
                        uplot.Series(label="S(F)", stroke="#3c6eb4", width=2)),
                scales={"x": uplot.Scale(time=False, range=(0.0, FORCE_MAX_N)),
                        "y": uplot.Scale(range=(0.0, 1.0))},
                title=_PLOT_TITLE, aspect=1.6, visible=False, padding=(14, 24, 0, 0))
        self.button.on_click(guarded(client, "Evaluation not started", lambda _: self.start(),
                                     self.result))

    def design_changed(self, design: HandDesign) -> None:
        self._choices = policy_choices(design, self._runs, self.own, self.level.value)
        update_menu(self.policy_menu, self._choices, self.own)
        self._mark_stale(design)

    def _level_changed(self) -> None:
        """Offer the policies of the level; at poses with every pose, goals in fours."""
        config = self.level.config()
        options = POSE_GOALS if config.level == "poses" and config.pose is None else GOALS
        if tuple(self.goals.options) != options:
            value = self.goals.value
            self.goals.options = options
            if value not in options:
                self.goals.value = options[0]  # type: ignore[misc]  # viser types it read-only
        self.design_changed(self._design())

    def offer_own(self, own: OwnPolicy | None) -> None:
        """Offer `own` first (and select it) while the editor's design is its design."""
        self.own = own
        self.design_changed(self._design())

    def _mark_stale(self, design: HandDesign) -> None:
        """Label the results on show stale when `design` is not the one they measured."""
        with self._lock:
            if self._shown is None:
                return
            measured, report = self._shown
            self.stale = design != measured
            title = (f"{_PLOT_TITLE} (stale: {measured.name} before the edit)" if self.stale
                     else _PLOT_TITLE)
            if self.plot.title != title:
                self.plot.title = title
            if not self._report_on_show:
                return
            content = (f"**Stale:** measured on {md_escape(measured.name)} before the design "
                       f"changed; evaluate again for the design in the editor.\n\n{report}"
                       if self.stale else report)
            if self.result.content != content:
                self.result.content = content

    def start(self) -> None:
        """Queue an evaluation of the current design (a second click while one is queued or
        running does nothing); it runs when the server's evaluation queue has a slot."""
        with self._lock:
            if self._job is not None and self._job.state in ("queued", "running"):
                return
            design = self._design()
            config = self.level.config()
            label = self.policy_menu.value
            args = (design.to_json(), self._choices[label], int(self.goals.value),
                    config.level, config.pose)
            self.button.disabled = True
            self._report_on_show = False
            label = f"{label} at level {self.level.describe()}" if config.level != "grasp" \
                else label
            self.result.content = (f"Queued **{md_escape(design.name)}** with "
                                   f"{md_escape(label)}...")
            run = guarded(self._client, "Evaluation failed", self._run, self.result)
            self._job = self._jobs.submit(lambda: run(args, design, label), self._queued)

    def _queued(self, place: int, waiting: int) -> None:
        self.result.content = (f"queued: {ordinal(place)} of {waiting} (the server runs "
                               f"{self._jobs.slots} evaluation"
                               f"{'s' if self._jobs.slots != 1 else ''} at once)")

    def _run(self, args: tuple[Any, ...], design: HandDesign, label: str) -> None:
        """On the queue's thread: the child process, followed until it ends (a design whose
        fingers overlap is refused first, as `studio evaluate` refuses it)."""
        from studio.errors import InfeasibleDesignError
        from studio.geometry.interference import check_feasible

        try:
            try:
                check_feasible(design)
            except InfeasibleDesignError as exc:
                self.result.content = f"**Cannot evaluate:** {md_escape(exc)}"
                return
            with self._lock:
                if self._closed:
                    return
                q = self._ctx.Queue()
                self._proc = proc = self._ctx.Process(target=run_evaluation, args=(*args, q),
                                                      daemon=True)
                proc.start()
            self.progress.value = 0.0  # type: ignore[misc]  # viser types it read-only
            self.progress.visible = True
            running = f"Evaluating **{md_escape(design.name)}** with {md_escape(label)}"
            self.result.content = f"{running}: estimating the time left."
            self._watch(q, proc, design, running)
        finally:
            self.button.disabled = False
            self.progress.visible = False

    def _watch(self, q: Any, proc: Any, design: HandDesign, running: str) -> None:
        t0 = time.perf_counter()
        while True:
            try:
                kind, payload = q.get(timeout=0.5)
            except queue.Empty:
                if not proc.is_alive():
                    self.result.content = "**Evaluation stopped** (the process ended)."
                    break
                continue
            if kind == "progress":  # (fraction of the planned steps, its time-left text)
                fraction, text = payload
                self.progress.value = 100.0 * float(fraction)  # type: ignore[misc]
                self.result.content = f"{running}: {text}."  # (our words and digits)
                continue
            if kind == "error":
                self.result.content = f"**Cannot evaluate:** {md_escape(payload)}"
            else:
                self.show(payload, design, time.perf_counter() - t0)
            break
        proc.join(timeout=5)

    def show(self, doc: dict[str, Any], design: HandDesign, wall_s: float) -> None:
        """Plot and list the results `doc` measured on `design` (marked stale when the
        editor's design is another by now)."""
        name = design.name
        self.last = doc
        forces = np.array([c["force"] for c in doc["curve"]])
        success = np.array([c["success"] for c in doc["curve"]])
        self.plot.data = (forces, success)
        self.plot.visible = True
        objects = " · ".join(f"{k} {v:.1f}" for k, v in doc["per_object"].items())
        se = f" ± {doc['auc_se']:.1f}" if doc.get("auc_se") is not None else ""
        poses = pose_table(doc.get("per_pose") or {})
        report = (
            f"**{md_escape(name)}: M = {doc['auc']:.1f}{se} %**, S(0) = "
            f"{doc['success_at_zero']:.2f}, "
            f"{doc['episodes']} episodes in {wall_s:.0f} s.\n\nPer object M [%]: {objects}\n\n"
            + (f"{poses}\n\n" if poses else "")
            + f"{md_escape(doc['metric_version'], code=True)}")
        with self._lock:
            self._shown = (design, report)
            self._report_on_show = True
            self._mark_stale(self._design())  # sets `stale`, then the report (marked if so)

    def close(self) -> None:
        """The tab closed: its queued evaluation leaves the queue, a running one ends."""
        with self._lock:
            self._closed = True
            if self._job is not None:
                self._jobs.cancel(self._job)
            if self._proc is not None and self._proc.is_alive():
                self._proc.terminate()
