"""Export panel: download the current design as STL parts (zip), 3MF, GLB or MJCF (zip)."""

from __future__ import annotations

import io
import tempfile
import threading
import zipfile
from collections.abc import Callable
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import viser

from studio.design import HandDesign
from studio.errors import StudioError
from studio.geometry.export import assembly_bytes, parts_3mf, parts_zip
from studio.geometry.interference import interference
from studio.geometry.parts import build_parts, print_orientation
from studio.ui.actions import guarded
from studio.ui.layout import panel_order
from studio.ui.markup import md_escape
from studio.ui.names import safe_filename

__all__ = ["EXPORTS", "ExportPanel", "export_bytes"]

EXPORTS: dict[str, tuple[str, str]] = {
    # key: (button label, file suffix)
    "stl": ("STL parts (zip)", "_parts.zip"),
    "3mf": ("3MF (all parts)", ".3mf"),
    "glb": ("GLB (assembled)", ".glb"),
    "mjcf": ("MJCF (zip)", "_mjcf.zip"),
}


def export_bytes(design: HandDesign, kind: str) -> bytes:
    """The bytes of one export of `design`."""
    if kind == "mjcf":
        from studio.model.mjcf import write_mjcf_files

        with tempfile.TemporaryDirectory() as tmp:
            files = write_mjcf_files(design, Path(tmp))
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
                for f in files:
                    zf.write(f, Path(f).name)
            return buf.getvalue()
    parts = build_parts(design)
    printable = {n: print_orientation(n, s, design) for n, s in parts.items()}
    if kind == "stl":
        return parts_zip(printable)
    if kind == "3mf":
        return parts_3mf(printable)
    return assembly_bytes(parts, "glb")


class ExportPanel:
    """Buttons that build an export on a worker thread and send it to this tab."""

    def __init__(self, client: viser.ClientHandle, design: Callable[[], HandDesign], *,
                 pool: Executor) -> None:
        """`pool` runs the builds: the server's, shared by its tabs and shut down by it."""
        self._client = client
        self._pool = pool
        self._design = design
        gui = client.gui
        with gui.add_folder("Export", order=panel_order("Export")):
            gui.add_markdown("Print-ready parts lie in print orientation; GLB and MJCF are "
                             "the assembled hand.")
            self.buttons = {}
            for kind, (label, _) in EXPORTS.items():
                self.buttons[kind] = gui.add_button(label, icon=viser.Icon.DOWNLOAD)
            self.status = gui.add_markdown("")
            self.anyway = gui.add_button("export anyway (fingers overlap)",
                                         icon=viser.Icon.ALERT_TRIANGLE, color="red",
                                         visible=False)
        self._lock = threading.Lock()
        self._refused: tuple[HandDesign, str] | None = None
        """The infeasible design and the export kind last refused (what "export anyway"
        sends, as the CLI's --allow-overlap does)."""
        for kind, button in self.buttons.items():
            button.on_click(self._click(kind))
        send_anyway = guarded(self._client, "Export failed", self._send_anyway, self.status)

        def anyway(_: object) -> None:
            self._pool.submit(send_anyway)

        self.anyway.on_click(guarded(self._client, "Export failed", anyway, self.status))

    def _click(self, kind: str) -> Callable[[object], None]:
        send = guarded(self._client, "Export failed", self._send, self.status)

        def handler(_: object) -> None:
            self._pool.submit(send, kind)

        return guarded(self._client, "Export failed", handler, self.status)

    def _send(self, kind: str) -> None:
        """On the pool: export `kind`, or refuse an infeasible design until "export anyway"."""
        design = self._design()
        check = interference(design)
        with self._lock:
            self._refused = None if check.feasible else (design, kind)
        if not check.feasible:
            label = EXPORTS[kind][0]
            self.status.content = (
                f'<span style="color:#d0021b"><b>Not exported:</b></span> '
                f"{md_escape(f'design {design.name!r} is infeasible: {check.describe()}')}. "
                f"**export anyway** downloads {md_escape(label)} as it is (the CLI's "
                f"`--allow-overlap`).")
            self.anyway.visible = True
            return
        self.anyway.visible = False
        send_export(self._client, design, kind, self.status)

    def _send_anyway(self) -> None:
        """On the pool: the refused export, if the editor still holds that design."""
        with self._lock:
            refused, self._refused = self._refused, None
        self.anyway.visible = False
        if refused is None or refused[0] != self._design():
            self.status.content = ("The design changed since the export was refused; "
                                   "choose the export again.")
            return
        design, kind = refused
        send_export(self._client, design, kind, self.status,
                    what=" anyway (fingers overlap)")


def send_export(client: viser.ClientHandle, design: HandDesign, kind: str, status: Any,
                what: str = "") -> None:
    """Build export `kind` of `design` and send it to the browser as a download, reporting
    in the markdown handle `status` (`what` names the design in the messages)."""
    label, suffix = EXPORTS[kind]
    status.content = f"Building {label}{what}..."
    try:
        data = export_bytes(design, kind)
    except StudioError as exc:
        status.content = f"**Export failed:** {md_escape(exc)}"
        return
    filename = safe_filename(design.name, suffix)
    client.send_file_download(filename, data, save_immediately=True)
    status.content = f"Sent {md_escape(filename)} ({len(data) / 1024:.0f} KiB)."
