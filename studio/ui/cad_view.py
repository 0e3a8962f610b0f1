"""Live CAD in the scene: rebuilds the printable parts of the editor's design off the UI thread."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import viser
from manifold3d import Manifold

from studio.design import HandDesign
from studio.errors import StudioError
from studio.geometry.interference import Interference, interference
from studio.geometry.parts import DEFAULT_SEGMENTS, build_parts, print_orientation
from studio.geometry.report import report
from studio.ui.actions import guarded
from studio.ui.markup import md_escape
from studio.ui.worker import LatestWorker

__all__ = ["CAD_ROOT", "CadView", "PART_COLOURS"]

CAD_ROOT = "/cad"
PART_COLOURS = {"palm": (236, 226, 206), "housing": (96, 99, 110)}
FINGER_COLOUR = (152, 186, 230)


@dataclass
class CadStats:
    """Latency of each rebuild: slider change received -> meshes sent [ms]."""

    latencies_ms: list[float] = field(default_factory=list)
    builds: int = 0
    last_triangles: int = 0


class CadView:
    """Owns `/cad/<part>` meshes and the print report of one tab."""

    def __init__(self, client: viser.ClientHandle, report_md: viser.GuiMarkdownHandle) -> None:
        self._client = client
        self._report_md = report_md
        self.show_housing = True
        self._handles: dict[str, viser.MeshHandle] = {}
        self.stats = CadStats()
        self._lock = threading.Lock()
        self._worker: LatestWorker[HandDesign] = LatestWorker(
            guarded(client, "CAD not rebuilt", self._rebuild, report_md), "cad-rebuild")
        # The print report (trimesh checks, slicing) waits for the slider to rest.
        self._reporter: LatestWorker[tuple[HandDesign, dict[str, Manifold]]] = LatestWorker(
            guarded(client, "No print report", self._report, report_md), "cad-report",
            delay=0.3)
        self.last_vertices: dict[str, np.ndarray] = {}
        self.on_built: Callable[[], None] | None = None
        """Told after each rebuild (on the worker's thread): the tab frames the hand."""
        self.on_check: Callable[[HandDesign, Interference], None] | None = None
        """Told each reported design's interference check (on the report's thread)."""

    def request(self, design: HandDesign) -> None:
        """Queue a rebuild; returns at once."""
        self._worker.submit(design)

    def idle(self, timeout: float = 10.0) -> bool:
        return self._worker.idle(timeout) and self._reporter.idle(timeout)

    def design_changed(self, design: HandDesign) -> None:
        self.request(design)

    def close(self) -> None:
        self._worker.close()
        self._reporter.close()

    def set_housing_visible(self, visible: bool) -> None:
        self.show_housing = visible
        handle = self._handles.get("housing")
        if handle is not None:
            handle.visible = visible

    def _rebuild(self, design: HandDesign, t0: float) -> None:
        try:
            parts = build_parts(design, DEFAULT_SEGMENTS)
            meshes = {n: p.to_mesh() for n, p in parts.items()}
        except StudioError as exc:  # a design the CAD refuses: say so, keep the last meshes
            self._report_md.content = f"**CAD error:** {md_escape(exc)}"
            return
        with self._client.atomic():
            for name, mesh in meshes.items():
                verts = np.asarray(mesh.vert_properties, dtype=np.float32)[:, :3] * 1e-3
                faces = np.asarray(mesh.tri_verts, dtype=np.uint32)
                self._handles[name] = self._client.scene.add_mesh_simple(
                    f"{CAD_ROOT}/{name}", verts, faces,
                    color=PART_COLOURS.get(name, FINGER_COLOUR),
                    visible=self.show_housing or name != "housing",
                )
                self.last_vertices[name] = verts
        self._client.flush()
        dt = (time.perf_counter() - t0) * 1e3
        with self._lock:
            self.stats.latencies_ms.append(dt)
            self.stats.builds += 1
            self.stats.last_triangles = sum(len(m.tri_verts) for m in meshes.values())
        if self.on_built is not None:
            self.on_built()
        self._reporter.submit((design, parts))

    def _report(self, item: tuple[HandDesign, dict[str, Manifold]], _t0: float) -> None:
        design, parts = item
        printable = {n: print_orientation(n, s, design) for n, s in parts.items()}
        self._report_md.content = report_markdown(report(design, printable))
        if self.on_check is not None:
            self.on_check(design, interference(design))  # (cached by the report's check)


def report_markdown(doc: dict) -> str:
    """The print report as a markdown table."""
    rows = ["| part | cm³ | g | filament m | bbox mm | ok |", "|---|---|---|---|---|---|"]
    check = doc.get("interference")
    overlaps: dict[str, list[str]] = {}  # part -> the fingers it overlaps
    for o in (check or {}).get("overlaps", ()):
        first, second = o["fingers"]
        for a, b in ((first, second), (second, first)):
            if b not in overlaps.setdefault(a, []):
                overlaps[a].append(b)
    for p in doc["parts"]:
        bbox = "×".join(f"{v:.0f}" for v in p["bbox_mm"])
        ok = "✔" if p["watertight"] and p["winding_consistent"] else "✘"
        if p["name"] in overlaps:
            ok = f"✘ overlaps {', '.join(overlaps[p['name']])}"
        rows.append(f"| {p['name']} | {p['volume_cm3']:.1f} | {p['mass_g']:.1f} | "
                    f"{p['filament_solid_m']:.1f} | {bbox} | {ok} |")
    walls = doc["crease_walls_mm"]
    rows.append("")
    rows.append(f"Total {doc['total_mass_g']:.0f} g. Thinnest crease wall "
                f"{min(walls.values()):.2f} mm (MCP {walls['mcp']:.2f}, PIP {walls['pip']:.2f}, "
                f"DIP {walls['dip']:.2f}). NinjaFlex Edge 1.19 g/cm³, PLA 1.24 g/cm³. "
                "Filament: 1.75 mm holding the solid volume (100 % infill); print times: "
                "`studio export --report` with PrusaSlicer (docs/printing.md).")
    if check is not None and not check["feasible"]:  # shown in red: the design cannot be built
        rows.insert(0, f'<span style="color:#d0021b"><b>Infeasible:</b> {check["message"]}'
                       '</span>\n')
    return "\n".join(rows)
