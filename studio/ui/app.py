"""The studio web app: one viser server, one independent editor session per browser tab."""

from __future__ import annotations

import contextlib
import io
import sys
import threading
import webbrowser
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np
import viser

from studio.design import PRESETS, HandDesign
from studio.errors import StudioError
from studio.ui.actions import guarded
from studio.ui.cad_view import CadView
from studio.ui.editor import Editor
from studio.ui.export_panel import ExportPanel
from studio.ui.framing import HandFramer, box_corners
from studio.ui.history import History
from studio.ui.job_queue import JobQueue
from studio.ui.layout import frame_default_view, panel_order
from studio.ui.origin import AccessPolicy, guarded_websocket_server
from studio.ui.policy_menu import OwnPolicy
from studio.ui.run_watch import RunsWatcher

if TYPE_CHECKING:
    from studio.ui.by_hand import ByHandPanel
    from studio.ui.evaluate_panel import EvaluatePanel
    from studio.ui.physics_view import PhysicsView
    from studio.ui.runs_panel import RunsPanel

__all__ = ["Panel", "Session", "Studio", "serve"]


class Panel(Protocol):
    """A part of a tab that follows the editor's design and is closed with the tab."""

    def design_changed(self, design: HandDesign) -> None:
        """The editor's design is now `design` (called on a UI thread: enqueue, don't build)."""

    def close(self) -> None:
        """Release threads, processes and scene nodes."""


@dataclass
class Session:
    """Everything one tab owns."""

    client: viser.ClientHandle
    history: History
    editor: Editor
    cad: CadView
    export: ExportPanel
    physics: PhysicsView | None = None
    """The MuJoCo preview with its player (None when the studio runs without physics)."""
    by_hand: ByHandPanel | None = None
    """Try a grasp by hand in the preview (None without physics)."""
    evaluate: EvaluatePanel | None = None
    """The background evaluation panel (None without physics)."""
    runs: RunsPanel | None = None
    """Runs, gallery, compare and progress (None without a runs folder)."""
    framer: HandFramer | None = None
    """Points the camera at the hand (on load, a preset change, the button)."""

    def panels(self) -> list[Panel]:
        """The panels that follow the design, in the order they are told of a change."""
        return [p for p in (self.cad, self.physics, self.by_hand, self.evaluate, self.runs)
                if p is not None]

    def design_changed(self, design: HandDesign) -> None:
        for panel in self.panels():
            panel.design_changed(design)

    def close(self) -> None:
        self.editor.close()
        for panel in self.panels():
            panel.close()


class Studio:
    """The server and its sessions. `sessions` is keyed by viser client id, behind a lock."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8080,
                 initial: HandDesign | None = None, physics: bool = True,
                 runs_dir: str | Path | None = "runs", token: str | None = None,
                 eval_slots: int | None = None) -> None:
        """`runs_dir`: the folder of search runs the runs panel lists and starts runs in
        (None: no runs panel). `token`: the access token a non-loopback `host` requires
        (None: a new one; see `url`); a loopback host needs none (studio.ui.origin).
        `eval_slots`: evaluations the server runs at once, all tabs together (None: one per
        core); the others wait in a queue whose place each tab shows."""
        self.physics = physics
        self.host = host
        self.access = AccessPolicy.for_host(host, token)
        # viser prints a banner with its URL, never the token's: `serve` prints the one URL.
        with guarded_websocket_server(self.access), contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=host, port=port, label="DASH Studio",
                                            verbose=False)
        if not self.access.installed:  # fail closed: never serve without the checks
            self.server.stop()
            raise StudioError("cannot install the studio's Origin check in this viser "
                              "version; not serving")
        if port not in (0, self.port):  # viser moved on to the next free port
            bound = self.port
            with contextlib.redirect_stdout(io.StringIO()):  # "(viser) Server stopped"
                self.server.stop()
            raise StudioError(f"port {port} is in use (the next free one was {bound}); "
                              f"choose another --port, or --port 0 for any free port")
        self.runs = None if runs_dir is None else RunsWatcher(runs_dir)
        self.jobs = JobQueue(eval_slots)
        # The server's worker threads, shared by every tab and shut down in `stop`: exports
        # (CAD builds) and the runs panel's actions (launch, stop, export) each have two.
        self.export_pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="export")
        self.runs_pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="runs-panel")
        self.initial = initial or PRESETS["v5"]
        self.sessions: dict[int, Session] = {}
        self._lock = threading.Lock()
        self.server.gui.configure_theme(control_width="large", dark_mode=False,
                                        show_logo=False, brand_color=(60, 110, 180))
        self.server.scene.set_up_direction("+z")
        self.server.scene.add_grid("/grid", width=0.4, height=0.4, cell_size=0.01,
                                   section_size=0.05, position=(0.0, 0.06, -0.05))
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    @property
    def token(self) -> str | None:
        return self.access.token

    @property
    def url(self) -> str:
        """The page's URL, with the token when one is required."""
        host = "127.0.0.1" if self.host in ("0.0.0.0", "::", "") else self.host
        host = f"[{host}]" if ":" in host else host
        query = "" if self.token is None else f"?token={self.token}"
        return f"http://{host}:{self.port}/{query}"

    def _connect(self, client: viser.ClientHandle) -> None:
        frame_default_view(client)
        history = History(self.initial)
        session_box: dict[str, Session] = {}
        # Every top-level element takes its place from studio.ui.layout.TOP_LEVEL.
        with client.gui.add_folder("Print report", expand_by_default=True,
                                   order=panel_order("Print report")):
            housing = client.gui.add_checkbox("show motor housing", True)
            report_md = client.gui.add_markdown("building...")
        cad = CadView(client, report_md)
        runs = None
        if self.runs is not None:  # its own docked window: runs, gallery, compare, progress
            from studio.ui.runs_panel import RunsPanel

            def load(design: HandDesign, own: OwnPolicy | None) -> None:  # built below
                session = session_box["s"]
                if session.physics is not None:
                    session.physics.player.offer_own(own)
                if session.evaluate is not None:
                    session.evaluate.offer_own(own)
                session.editor.set_design(design)

            runs = RunsPanel(client, self.runs, lambda: history.current, load,
                             physics=self.physics, pool=self.runs_pool)
        housing.on_update(guarded(client, "Housing not toggled",
                                  lambda _: cad.set_housing_visible(housing.value)))

        def on_change(design: HandDesign) -> None:
            session_box["s"].design_changed(design)

        editor = Editor(client, history, on_change)
        cad.on_check = editor.show_feasibility
        export = ExportPanel(client, lambda: history.current, pool=self.export_pool)
        session = Session(client, history, editor, cad, export, runs=runs)
        session_box["s"] = session
        if self.physics:
            from studio.ui.by_hand import ByHandPanel
            from studio.ui.evaluate_panel import EvaluatePanel
            from studio.ui.physics_view import PhysicsView

            snapshots = None if self.runs is None else self.runs.snapshots
            session.physics = PhysicsView(client, history.current, snapshots)
            session.by_hand = ByHandPanel(client, session.physics)
            session.evaluate = EvaluatePanel(client, lambda: history.current, snapshots,
                                             jobs=self.jobs)
        framer = HandFramer(client, lambda: _hand_points(session),
                            ("cad", "physics") if session.physics is not None else ("cad",))
        session.framer = framer
        cad.on_built = lambda: framer.built("cad")
        editor.on_preset = framer.request
        editor.frame_button.on_click(guarded(client, "View not framed",
                                             lambda _: framer.request()))
        if session.physics is not None:
            session.physics.on_built = lambda: framer.built("physics")
        with self._lock:
            self.sessions[client.client_id] = session
        cad.request(history.current)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            session = self.sessions.pop(client.client_id, None)
        if session is not None:
            session.close()

    def stop(self) -> None:
        with self._lock:
            sessions = list(self.sessions.values())
            self.sessions.clear()
        for s in sessions:
            s.close()
        if self.runs is not None:
            self.runs.close()  # the runs themselves go on
        for pool in (self.export_pool, self.runs_pool):
            pool.shutdown(wait=False, cancel_futures=True)
        self.server.stop()


def _hand_points(session: Session) -> np.ndarray | None:
    """Corners of the boxes around the CAD and the physics preview when it is shown [m]
    (None before the CAD's first build)."""
    cad = list(session.cad.last_vertices.values())
    if not cad:
        return None
    boxes = [box_corners(np.concatenate(cad))]
    physics = session.physics
    sim = None if physics is None or not physics.show.value else physics.box()  # (hidden: not)
    if sim is not None:
        boxes.append(box_corners(sim))
    return np.concatenate(boxes)


def serve(host: str = "127.0.0.1", port: int = 8080, open_browser: bool = False,
          initial: HandDesign | None = None, runs_dir: str | Path = "runs",
          eval_slots: int | None = None) -> None:
    """Run the studio until interrupted."""
    studio = Studio(host, port, initial, runs_dir=runs_dir, eval_slots=eval_slots)
    url = studio.url
    if studio.token is not None:
        print(f"WARNING: serving on {host}, reachable from other machines. Anyone with the "
              f"URL below (it holds the access token) can drive the studio and start runs "
              f"in its runs folder; the connection is not encrypted. Prefer the default "
              f"127.0.0.1 with an SSH tunnel.", file=sys.stderr, flush=True)
    print(f"DASH Studio at {url}  (Ctrl+C to stop)", flush=True)
    if open_browser:
        webbrowser.open(url)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        studio.stop()
