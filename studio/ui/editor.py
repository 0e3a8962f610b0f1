"""Design editor panel: grouped parameter sliders, presets, reset, undo/redo, JSON in and out."""

from __future__ import annotations

import dataclasses
import json
import threading
from collections.abc import Callable
from typing import Any

import viser

from studio.design import (
    MAX_DESIGN_BYTES,
    PARAMETERS,
    PRESETS,
    HandDesign,
    ParameterSpec,
    parse_design,
)
from studio.errors import StudioError
from studio.ui.actions import guarded
from studio.ui.history import History
from studio.ui.layout import panel_order
from studio.ui.markup import md_escape
from studio.ui.names import safe_filename
from studio.ui.uploads import cap_uploads

__all__ = ["GROUPS", "MAX_UPLOAD_BYTES", "Editor"]

MAX_UPLOAD_BYTES = MAX_DESIGN_BYTES
"""Largest design upload [bytes]: the design-file cap, checked when the upload is announced,
before it is sent."""

GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("Palm", ("palm_width", "palm_height")),
    ("Index placement", ("index_x", "index_y", "index_yaw")),
    ("Middle placement", ("middle_x", "middle_y", "middle_yaw")),
    ("Ring placement", ("ring_x", "ring_y", "ring_yaw")),
    ("Thumb placement", ("thumb_x", "thumb_y", "thumb_yaw")),
    ("Phalanges", ("proximal_length", "middle_length", "distal_length")),
    ("Finger section", ("finger_width", "finger_thickness")),
)
_LABELS = {
    "palm_width": "width", "palm_height": "height", "proximal_length": "proximal",
    "middle_length": "middle", "distal_length": "distal", "finger_width": "width",
    "finger_thickness": "thickness",
}
_SPEC = {p.name: p for p in PARAMETERS}


def _label(spec: ParameterSpec) -> str:
    short = _LABELS.get(spec.name, spec.name.split("_", 1)[-1])
    return f"{short} [{spec.unit}]"


class Editor:
    """Per-tab editor. `on_change(design)` fires (on a viser callback thread) after every edit."""

    def __init__(self, client: viser.ClientHandle, history: History,
                 on_change: Callable[[HandDesign], None]) -> None:
        self._client = client
        self._history = history
        self._on_change = on_change
        self._syncing = threading.local()
        self._base = history.current.name if history.current.name in PRESETS else "v5"
        gui = client.gui
        self.sliders: dict[str, viser.GuiSliderHandle] = {}
        with gui.add_folder("Design", order=panel_order("Design")):
            self.preset = gui.add_dropdown("preset", (*PRESETS, "custom"),
                                           initial_value=history.current.name
                                           if history.current.name in PRESETS else "custom")
            self.name = gui.add_text("name", history.current.name)
            row = gui.add_button_group("history", ("undo", "redo", "reset"))
            self.tip = gui.add_dropdown("fingertip", _SPEC["fingertip"].choices or (),
                                        initial_value=history.current.fingertip)
        for title, names in GROUPS:
            with gui.add_folder(title, expand_by_default=title in ("Palm", "Phalanges"),
                                order=panel_order(title)):
                for n in names:
                    spec = _SPEC[n]
                    assert spec.min is not None and spec.max is not None
                    step = 0.1 if spec.unit == "deg" else 0.5
                    self.sliders[n] = gui.add_slider(
                        _label(spec), min=spec.min, max=spec.max, step=step,
                        initial_value=float(getattr(history.current, n)),
                        hint=spec.description,
                    )
        with gui.add_folder("Design file", order=panel_order("Design file")):
            self.download = gui.add_button("download design JSON", icon=viser.Icon.DOWNLOAD)
            self.upload = gui.add_upload_button("upload design JSON", icon=viser.Icon.UPLOAD,
                                                mime_type="application/json")
            self.message = gui.add_markdown("")

        def safe(fn: Callable[[Any], None], title: str = "Design not changed") -> Any:
            return guarded(client, title, fn, self.message)

        for n, slider in self.sliders.items():
            slider.on_update(safe(self._slider_cb(n)))
        self.tip.on_update(safe(lambda _: self._edit("fingertip", self.tip.value)))
        self.name.on_update(safe(lambda _: self._rename(self.name.value)))
        self.preset.on_update(safe(lambda _: self._load_preset(self.preset.value)))
        row.on_click(safe(lambda event: self._history_action(event.target.value)))
        self.download.on_click(safe(lambda _: self._download(), "Design not downloaded"))
        self.upload.on_upload(safe(lambda _: self._upload(), "Design not loaded"))
        cap_uploads(client, MAX_UPLOAD_BYTES, self._too_large)

    # ---- edits -------------------------------------------------------------------------
    @property
    def design(self) -> HandDesign:
        return self._history.current

    def _slider_cb(self, name: str) -> Callable[[object], None]:
        return lambda _: self._edit(name, float(self.sliders[name].value))

    def _edit(self, name: str, value: object) -> None:
        if getattr(self._syncing, "on", False):
            return
        current = self._history.current
        if getattr(current, name) == value:
            return
        try:
            changes: dict[str, Any] = {name: value, "name": _custom(current.name)}
            design = dataclasses.replace(current, **changes)
        except StudioError as exc:
            self.show_error(str(exc))
            return
        self._commit(self._history.push(design, key=name))

    def _rename(self, name: str) -> None:
        if getattr(self._syncing, "on", False) or not name.strip():
            return
        design = dataclasses.replace(self._history.current, name=name.strip()[:64])
        self._history.push(design, key="name")

    def _load_preset(self, name: str) -> None:
        if getattr(self._syncing, "on", False) or name not in PRESETS:
            return
        self._base = name
        self.set_design(PRESETS[name])

    def set_design(self, design: HandDesign) -> None:
        """Make `design` current (a new undo step) and move every control to it."""
        self._commit(self._history.push(design))

    def _history_action(self, action: str) -> None:
        if action == "undo":
            design = self._history.undo()
        elif action == "redo":
            design = self._history.redo()
        else:  # reset to the preset this design started from
            design = self._history.push(PRESETS[self._base])
        self._commit(design)

    def _commit(self, design: HandDesign) -> None:
        self.sync_controls(design)
        self.message.content = ""
        self._on_change(design)

    def sync_controls(self, design: HandDesign) -> None:
        """Move the controls to `design` without firing edits."""
        self._syncing.on = True
        try:
            with self._client.atomic():
                for n, slider in self.sliders.items():
                    value = float(getattr(design, n))
                    if slider.value != value:
                        slider.value = value  # type: ignore[misc]  # viser's typed read-only
                self.tip.value = design.fingertip  # type: ignore[misc]
                self.preset.value = (  # type: ignore[misc]
                    design.name if design.name in PRESETS else "custom")
                self.name.value = design.name  # type: ignore[misc]
        finally:
            self._syncing.on = False

    # ---- files -------------------------------------------------------------------------
    def _download(self) -> None:
        data = (json.dumps(self.design.to_json(), indent=2) + "\n").encode()
        self._client.send_file_download(safe_filename(self.design.name, ".json"), data,
                                         save_immediately=True)

    def _too_large(self, filename: str, size: int) -> None:
        self.show_error(f"{safe_filename(filename, '', 'upload')}: {size} bytes is too large "
                        f"for a design file; allowed: at most {MAX_UPLOAD_BYTES} bytes")

    def _upload(self) -> None:
        file = self.upload.value
        if len(file.content) > MAX_UPLOAD_BYTES:
            self._too_large(file.name, len(file.content))
            return
        try:
            design = parse_design(file.content, source=safe_filename(file.name, "", "upload"))
        except StudioError as exc:
            self.show_error(str(exc))
            return
        self.set_design(design)
        self.message.content = f"Loaded **{md_escape(design.name)}**."

    def show_error(self, text: str) -> None:
        self.message.content = f"**Not loaded:** {md_escape(text)}"
        self._client.add_notification("Design not changed", text, color="red",
                                      auto_close_seconds=8.0)


def _custom(name: str) -> str:
    return "custom" if name in PRESETS else name
