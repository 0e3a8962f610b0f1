"""The runs panel of one tab: configure, launch, stop and resume co-design searches, and follow
the selected run in the Gallery, Compare and Progress tabs.

A docked window beside the editor with four tabs. Runs are detached processes
(`RunsWatcher.launch`): closing the tab or the server does not stop them. The panel only
reads their stores, through the server's RunsWatcher, which calls `runs_changed` here.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import numpy as np
import viser

from studio.design import HandDesign, save_design
from studio.errors import SearchError, StudioError
from studio.search.config import (
    DEFAULT_BUDGET,
    SEARCH_BUDGETS,
    PoolEntry,
    SearchConfig,
    budget_summary,
    config_from_json,
)
from studio.search.pool import confine_entry
from studio.search.snapshot import Elite, RunSnapshot
from studio.ui.actions import guarded
from studio.ui.compare import Compare
from studio.ui.export_panel import send_export
from studio.ui.gallery import EXPORT_KINDS, Gallery, seed_of
from studio.ui.markup import md_escape
from studio.ui.policy_menu import OwnPolicy, metric_level
from studio.ui.progress_plots import ProgressPlots
from studio.ui.run_watch import RunsWatcher

__all__ = ["EDITOR_DESIGN_FILE", "PANEL_WIDTH", "RunsPanel", "runs_table"]

PANEL_WIDTH = 450
"""Width of the docked runs window once opened [px]; it starts minimized."""
EDITOR_DESIGN_FILE = "editor_design.json"
"""Where a run seeded with the editor's design keeps that design (in its run folder)."""
_NO_RUN = "(no runs yet)"
_BUDGETS = tuple(SEARCH_BUDGETS)


def _status(snap: RunSnapshot) -> str:
    if snap.status == "stopped" and (snap.reason or "").startswith("created"):
        return "starting"
    return snap.status


def _metric(snap: RunSnapshot) -> str:
    """The run's metric version, marked when it is not the one this studio scores under."""
    from studio.search.pool import current_metric_version

    version = snap.metric_version or "grasp-v1 (not recorded)"
    if snap.metric_version == current_metric_version():
        return "current"
    return f"**old: {md_escape(version.split(':')[0])}**, not comparable"


def runs_table(runs: dict[str, RunSnapshot], runs_dir: Path) -> str:
    """Markdown: every run of the folder with its status and progress, newest first."""
    where = md_escape(str(runs_dir.resolve()), code=True)
    if not runs:
        command = md_escape(f"studio search --run-dir {runs_dir / 'NAME'}", code=True)
        return (f"No runs yet in {where}. Configure one below and launch it; runs started "
                f"with {command} show up here too.")
    rows = [f"Runs in {where}:", "", "| run | status | candidates | designs | pool | "
            "best M | metric |", "|---|---|---|---|---|---|---|"]
    for snap in sorted(runs.values(), key=lambda s: -(s.updated_at or 0.0)):
        best = "-" if snap.best_auc is None else f"{snap.best_auc:.1f} %"
        rows.append(f"| {md_escape(snap.name)} | {_status(snap)} | {_candidates(snap)} | "
                    f"{snap.designs_evaluated} | {snap.pool_size} | {best} | {_metric(snap)} |")
    return "\n".join(rows)


def _candidates(snap: RunSnapshot) -> str:
    """Candidates ended of N, or with a wall budget of its minutes worked."""
    if snap.wall_s is not None:
        worked = "-" if snap.active_s is None else f"{snap.active_s / 60:.0f}"
        return f"{snap.candidates_done} ({worked}/{snap.wall_s / 60:g} min)"
    return f"{snap.candidates_done}/{'?' if snap.N is None else snap.N}"


class RunsPanel:
    """Runs, Gallery, Compare and Progress tabs of one browser tab."""

    def __init__(self, client: viser.ClientHandle, watcher: RunsWatcher,
                 design: Callable[[], HandDesign],
                 load: Callable[[HandDesign, OwnPolicy | None], None],
                 physics: bool = True, *, pool: Executor) -> None:
        """`load(design, own)` puts a gallery design into the editor; `own` is its verified
        policy, which play and evaluate offer first (None: its policy file is unverified).
        `pool` runs the slow actions (launch, stop, export): the server's, shut down by it."""
        self._client = client
        self._pool = pool
        self._watcher = watcher
        self._design = design
        self._load = load
        self._lock = threading.RLock()
        self._runs: dict[str, RunSnapshot] = {}
        self._loaded: tuple[HandDesign, Path] | None = None
        self.selected: str | None = None
        gui = client.gui
        self.window = gui.add_panel(order=10)
        with self.window.add_tab("Runs", viser.Icon.LIST_DETAILS):
            self._build_runs_tab(gui)
        with self.window.add_tab("Gallery", viser.Icon.PHOTO):
            self.gallery = Gallery(client, self._thumbnail, self._card_action)
            self.gallery_message = gui.add_markdown("")
        with self.window.add_tab("Compare", viser.Icon.ARROWS_DIFF):
            self.compare = Compare(client, physics)
        with self.window.add_tab("Progress", viser.Icon.CHART_LINE):
            self.progress = ProgressPlots(client)
        self.window.dock_left()
        self.window.set_width(PANEL_WIDTH)
        # It starts as a rail of its tab names (a click on one opens it), so the default view
        # has room for the CAD and the physics preview.
        self.window.minimize()
        watcher.subscribe(self)

    # ---- the runs tab ---------------------------------------------------------------------
    def _build_runs_tab(self, gui: Any) -> None:
        self.table = gui.add_markdown("")
        self.run = gui.add_dropdown("run", (_NO_RUN,), initial_value=_NO_RUN)
        self.bar = gui.add_progress_bar(0.0, animated=False)
        self.state = gui.add_markdown("")
        self.actions = gui.add_button_group("selected run", ("stop run", "resume run"))
        with gui.add_folder("New search"):
            self.name = gui.add_text("run name", _new_name())
            self.budget = gui.add_dropdown("budget", _BUDGETS, initial_value=DEFAULT_BUDGET)
            self.budget_size = gui.add_markdown(_budget_text(DEFAULT_BUDGET))
            base = SearchConfig.for_budget(DEFAULT_BUDGET)
            self.algorithm = gui.add_dropdown(
                "algorithm", ("ga", "bo"), initial_value=base.algorithm,
                hint="ga: the paper's genetic algorithm (crossover and mutation of pool "
                     "designs); bo: Gaussian-process Bayesian optimization of M, fingers' "
                     "overlap as a constraint")
            self.N = gui.add_number("N", base.N, step=1, hint="candidates to sample")
            self.xi = gui.add_number("xi", base.transfer.xi, step=0.01,
                                     hint="stepping-stone spacing (normalized distance)")
            self.q = gui.add_number("q [%]", base.transfer.q, step=0.5,
                                    hint="a stone with M at or above q joins the elite pool")
            self.q_frac = gui.add_number(
                "q_frac", base.transfer.q_frac or 0.0, step=0.01, min=0.0, max=2.0,
                hint="instead of q: a stone passes at this fraction of its chain source's M "
                     "(the same episodes); 0: the absolute q")
            self.tune_margin = gui.add_number(
                "tune margin", _margin_value(base.transfer.tune_margin), step=0.5, min=0.0,
                max=_NO_MARGIN, hint="fine-tune a stone only when its M is at most this many "
                "points below q (one further below fails at once); 100: every stone below q")
            self.theta = gui.add_number("theta_M", float(base.theta_M), step=0.01,  # type: ignore[arg-type]
                                        hint="mutation range, a fraction of each range")
            self.K = gui.add_number("K (confirm top)", base.confirm_top, step=1, min=0,
                                    hint="the pool's best K are re-scored at the "
                                         "budget's confirmation goals before they rank "
                                         "(confirmed M); 0: rank by screened M")
            self.V = gui.add_number("V (validate top)", base.validate_top, step=1, min=0,
                                    hint="once the run ends, its best min(V, K) and the seeds "
                                         "are re-scored on held-out episodes (validated M); "
                                         "0: none")
            self.pool_v3 = gui.add_checkbox("pool: v3", True, hint="v3 with its shipped expert")
            self.pool_v5 = gui.add_checkbox("pool: v5", True, hint="v5 with its shipped expert")
            self.pool_editor = gui.add_checkbox(
                "pool: editor design", False,
                hint="the design in the editor, with the expert of its nearest seed (or the "
                     "policy of the run design it was loaded from, while unchanged)")
            self.pool_json = gui.add_text(
                "pool JSON", "",
                hint='optional, replaces v3/v5: [{"design": "v5", "policy": "FILE.pt"}, ...]')
            self.launch = gui.add_button("launch search", icon=viser.Icon.PLAYER_PLAY)
            self.message = gui.add_markdown("")
        client = self._client
        self.run.on_update(guarded(client, "Run not shown", lambda _: self._select(
            self.run.value), self.state))
        self.budget.on_update(guarded(client, "Budget not applied", lambda _: (
            self._budget_defaults(self.budget.value)), self.message))
        self.launch.on_click(guarded(client, "Search not launched", lambda _: self._launch(),
                                     self.message))
        run_action = guarded(client, "Run action failed", self._run_action, self.state)
        self.actions.on_click(guarded(client, "Run action failed", lambda event: (
            self._pool.submit(run_action, event.target.value, self.selected)), self.state))

    def _budget_defaults(self, budget: str) -> None:
        base = SearchConfig.for_budget(budget)
        self.N.value = base.N
        self.xi.value = base.transfer.xi
        self.q.value = base.transfer.q
        self.theta.value = float(base.theta_M)  # type: ignore[arg-type]
        self.q_frac.value = base.transfer.q_frac or 0.0
        self.tune_margin.value = _margin_value(base.transfer.tune_margin)
        self.K.value = base.confirm_top
        self.V.value = base.validate_top
        self.budget_size.content = _budget_text(budget)

    def config(self, run_dir: Path) -> SearchConfig:
        """The search config the form describes (SearchError naming the bad field)."""
        pool: list[PoolEntry] = []
        text = self.pool_json.value.strip()
        if text:
            try:
                doc = json.loads(text)
            except json.JSONDecodeError as exc:
                raise SearchError(f"pool JSON: malformed JSON at column {exc.colno}: "
                                  f"{exc.msg}") from None
            except RecursionError:
                raise SearchError("pool JSON: nested too deeply; give a list of "
                                  "{\"design\": ..., \"policy\": ...} objects") from None
            except ValueError as exc:  # an integer of more digits than Python converts
                raise SearchError(f"pool JSON: unreadable: {str(exc).split(':')[0]}") from None
            pool += [confine_entry(e, self._pool_roots(), "pool JSON")
                     for e in config_from_json({"initial_pool": doc}, "pool JSON").initial_pool]
        else:
            pool += [PoolEntry(p) for p, box in (("v3", self.pool_v3), ("v5", self.pool_v5))
                     if box.value]
        if self.pool_editor.value:
            pool.append(PoolEntry(str(run_dir.resolve() / EDITOR_DESIGN_FILE),
                                  str(self._editor_policy())))
        if not pool:
            raise SearchError("the initial pool is empty: tick v3, v5 or the editor design, "
                              "or give pool JSON")
        return SearchConfig.for_budget(
            self.budget.value, algorithm=self.algorithm.value, N=_integral(self.N.value),
            xi=self.xi.value, q=self.q.value,
            q_frac=float(self.q_frac.value) or None, theta_M=self.theta.value,
            tune_margin=_margin(self.tune_margin.value), confirm_top=_integral(self.K.value),
            validate_top=_integral(self.V.value), initial_pool=tuple(pool))

    def _pool_roots(self) -> tuple[Path, ...]:
        """Where pool JSON from the browser may point: the runs folder, the shipped experts."""
        from studio.policies.experts import POLICY_DIR

        return (self._watcher.runs_dir, POLICY_DIR)

    def _editor_policy(self) -> Path:
        from studio.policies.experts import nearest_seed_policy

        design = self._design()
        if self._loaded is not None and self._loaded[0] == design and \
                self._loaded[1].is_file():
            return self._loaded[1]
        near = nearest_seed_policy(design, current_only=True)
        if near is None:
            raise SearchError("the editor design has no expert to start from: no shipped "
                              "expert in studio/policies/experts trained under the current "
                              "metric; give its policy with pool JSON")
        return near

    def _launch(self) -> None:
        try:
            name = self.name.value.strip()
            folder = self._watcher.run_dir(name)
            config = self.config(folder)
        except StudioError as exc:
            self._error("Search not launched", str(exc))
            return
        self.launch.disabled = True
        self.message.content = (f"Starting run **{md_escape(name)}** (checking the initial "
                                f"pool)...")
        design = self._design() if self.pool_editor.value else None
        self._pool.submit(guarded(self._client, "Search not launched", self._start, self.message),
                          name, folder, config, design)

    def _start(self, name: str, folder: Path, config: SearchConfig,
               design: HandDesign | None) -> None:
        written: Path | None = None
        try:
            if design is not None:
                if (folder / "run.sqlite").exists():
                    raise SearchError(f"a run named {name!r} exists already; choose another "
                                      f"name")
                written = save_design(design, folder / EDITOR_DESIGN_FILE)
            proc = self._watcher.launch(name, config)
        except Exception as exc:
            if written is not None and not (folder / "run.sqlite").exists():
                written.unlink(missing_ok=True)
                if folder.is_dir() and not any(folder.iterdir()):
                    folder.rmdir()
            if not isinstance(exc, StudioError):
                raise  # guarded: "internal error: ..." and the traceback in the log
            self._error("Search not launched", str(exc))
            return
        finally:
            self.launch.disabled = False
        self.message.content = (f"Run **{md_escape(name)}** started (process {proc.pid}, log "
                                f"`{folder / 'run.log'}`). It goes on when this tab or the "
                                f"server closes.")
        self.name.value = _new_name()
        with self._lock:
            self.selected = name
        self._watcher.kick()

    def _run_action(self, action: str, name: str | None) -> None:
        if name is None:
            self._error("No run selected", "pick a run first")
            return
        try:
            if action == "stop run":
                if self._watcher.stop(name):
                    self.state.content = (f"Stop requested: **{md_escape(name)}** ends at its next "
                                          f"stone boundary; resume continues it.")
                else:
                    self.state.content = f"**{md_escape(name)}** is not running."
            else:
                snap = self._runs.get(name)
                if snap is not None and snap.status in ("running", "finished"):
                    self.state.content = (f"**{md_escape(name)}** is {snap.status}; nothing to "
                                          f"resume.")
                    return
                proc = self._watcher.resume(name)
                self.state.content = f"Resuming **{md_escape(name)}** (process {proc.pid})."
        except StudioError as exc:
            self._error(f"Cannot {action.split(maxsplit=1)[0]} {name}", str(exc))

    def _error(self, title: str, text: str) -> None:
        self.message.content = f"**{md_escape(title)}:** {md_escape(text)}"
        self._client.add_notification(title, text, color="red", auto_close_seconds=8.0)

    # ---- following the runs ---------------------------------------------------------------
    def runs_changed(self, runs: dict[str, RunSnapshot], changed: set[str]) -> None:
        with self._lock:
            self._runs = runs
            self.table.content = runs_table(runs, self._watcher.runs_dir)
            names = tuple(sorted(runs)) or (_NO_RUN,)
            if self.selected not in runs:
                newest = max(runs.values(), key=lambda s: s.updated_at or 0.0, default=None)
                self.selected = None if newest is None else newest.name
                changed = changed | set(runs)
            if tuple(self.run.options) != names:
                self.run.options = names
            if self.selected is not None and self.run.value != self.selected:
                self.run.value = self.selected  # type: ignore[misc]  # fires _select
            elif self.selected in changed or self.selected is None:
                self._show(self.selected)

    def _select(self, name: str) -> None:
        with self._lock:
            if name not in self._runs:
                return
            self.selected = name
            self._show(name)

    def _show(self, name: str | None) -> None:
        snap = self._runs.get(name) if name is not None else None
        self.gallery.show(snap)
        self.compare.show(snap)
        self.progress.show(snap)
        if snap is None:
            self.bar.value = 0.0  # type: ignore[misc]
            self.state.content = ""
            return
        self.bar.value = 100.0 * snap.fraction_done  # type: ignore[misc]
        lines = [f"**{md_escape(snap.name)}**: {_status(snap)}"
                 + (f" ({md_escape(snap.reason)})"
                    if snap.reason and _status(snap) != "starting" else "")
                 + f"; {_candidates(snap)} candidates ended, "
                   f"{snap.candidates_running} running."]
        lines += [f"- {md_escape(m)}" for m in snap.events[:4]]
        self.state.content = "\n".join(lines)

    def thumbnail_ready(self, key: str) -> None:
        self.gallery.thumbnail_ready(key)

    def _thumbnail(self, snap: RunSnapshot, elite: Elite) -> np.ndarray | None:
        return self._watcher.thumbnail(snap.run_dir, elite, seed_of(elite, snap))

    # ---- gallery actions ------------------------------------------------------------------
    def _card_action(self, action: str, snap: RunSnapshot, elite: Elite) -> None:
        if action == "load":
            design = elite.design(snap.name)
            policy = snap.run_dir / elite.policy
            own = OwnPolicy(design, f"own policy of design {elite.id} (run "
                                    f"{snap.run_dir.name})", str(policy),
                            metric_level(snap.metric_version)) \
                if elite.id in snap.verified else None
            with self._lock:
                self._loaded = (design, policy)
            self._load(design, own)
            offer = ("Play and Evaluate offer its own policy first. " if own is not None else
                     "Its policy file is not verified yet, so Play and Evaluate do not offer "
                     "it. ")
            self.gallery_message.content = (
                f"Loaded design {elite.id} into the editor as **{md_escape(design.name)}**. "
                f"{offer}Tick 'pool: editor design' in the Runs tab to seed a new run with it.")
        elif action in ("A", "B"):
            self.compare.pick(action, elite)
            self.gallery_message.content = f"Design {elite.id} is {action} in the Compare tab."
        else:
            self._pool.submit(guarded(self._client, "Export failed", self._export,
                                      self.gallery_message), snap, elite, EXPORT_KINDS[action])

    def _export(self, snap: RunSnapshot, elite: Elite, kind: str) -> None:
        send_export(self._client, elite.design(snap.name), kind, self.gallery_message,
                    f" of design {elite.id}")

    def design_changed(self, design: HandDesign) -> None:
        """Nothing here follows the editor's design live (launch reads it when clicked)."""

    def close(self) -> None:
        self._watcher.unsubscribe(self)
        self.compare.close()


def _budget_text(budget: str) -> str:
    """The budget's size under the dropdown (the studio's own text: nothing to escape)."""
    return f"*{budget}*: {budget_summary(budget)}."


def _new_name() -> str:
    return time.strftime("run-%Y%m%d-%H%M%S")


_NO_MARGIN = 100.0
"""The tune margin field's value for "fine-tune every stone below q" (`tune_margin` None: M
is a percentage, so no stone is further than 100 points below q)."""


def _margin_value(margin: float | None) -> float:
    return _NO_MARGIN if margin is None else float(margin)


def _margin(value: float) -> float | None:
    """The form's tune margin as the config's (100 or more: None, every stone below q)."""
    return None if float(value) >= _NO_MARGIN else float(value)


def _integral(value: float) -> object:
    """A whole number typed in a number field as an int (other values go on to be refused)."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value
