"""Design editor panel: grouped parameter sliders, presets, reset, undo/redo, JSON in and out.

A number typed outside a parameter's range is set to the nearest bound, and the tab says so,
once the field has rested `CLAMP_AFTER_S`: the browser sends the field's value at every
keystroke (typing 80 into [69, 99] sends 8 first), and clamps it itself when the field loses
focus. By then the design, the field and the notice agree.
"""

from __future__ import annotations

import dataclasses
import json
import math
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
from studio.errors import DesignError, StudioError
from studio.geometry.interference import Interference
from studio.ui.actions import guarded
from studio.ui.feasibility import placement_notes
from studio.ui.history import History
from studio.ui.layout import panel_order
from studio.ui.markup import md_escape
from studio.ui.names import safe_filename
from studio.ui.uploads import UploadReceiver

__all__ = ["CLAMP_AFTER_S", "GROUPS", "MAX_UPLOAD_BYTES", "Editor"]

MAX_UPLOAD_BYTES = MAX_DESIGN_BYTES
"""Largest design upload [bytes]: the design-file cap, checked when the upload is announced,
before it is sent."""
CLAMP_AFTER_S = 0.8
"""How long a typed out-of-range value rests in its field before the editor sets it to the
nearest bound [s] (a pause longer than between keystrokes)."""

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
_GROUP = {n: title for title, names in GROUPS for n in names}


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
        self._clamp_lock = threading.Lock()
        self._clamps: dict[str, threading.Timer] = {}
        self._base = history.current.name if history.current.name in PRESETS else "v5"
        gui = client.gui
        self.sliders: dict[str, viser.GuiSliderHandle] = {}
        self.overlap_notes: dict[str, viser.GuiMarkdownHandle] = {}
        self.field_notes: dict[str, viser.GuiMarkdownHandle] = {}
        """Per slider group, under its sliders: a value set to the nearest bound (hidden:
        none since the last edit)."""
        self._feasible = True
        """Per finger, in its placement folder: the fingers it overlaps (hidden: none)."""
        with gui.add_folder("Design", order=panel_order("Design")):
            self.preset = gui.add_dropdown("preset", (*PRESETS, "custom"),
                                           initial_value=history.current.name
                                           if history.current.name in PRESETS else "custom")
            self.name = gui.add_text("name", history.current.name)
            row = gui.add_button_group("history", ("undo", "redo", "reset"))
            self.tip = gui.add_dropdown("fingertip", _SPEC["fingertip"].choices or (),
                                        initial_value=history.current.fingertip)
            self.frame_button = gui.add_button(
                "frame the hand", icon=viser.Icon.FOCUS_CENTERED,
                hint="point the camera at the CAD and the physics preview")
        self.on_preset: Callable[[], None] | None = None
        """Told after a preset is loaded: the tab frames the new hand once it is built."""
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
                self.field_notes[title] = gui.add_markdown("", visible=False)
                finger = title.split()[0].lower()
                if title.endswith(" placement"):  # where an overlap of this finger is said
                    self.overlap_notes[finger] = gui.add_markdown("", visible=False)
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
        self.uploads = UploadReceiver(client, self.upload, MAX_UPLOAD_BYTES, self._upload,
                                      self._too_large)

    # ---- edits -------------------------------------------------------------------------
    @property
    def design(self) -> HandDesign:
        return self._history.current

    def close(self) -> None:
        """Cancel pending clamps (the tab is gone)."""
        with self._clamp_lock:
            for timer in self._clamps.values():
                timer.cancel()
            self._clamps.clear()

    def _slider_cb(self, name: str) -> Callable[[object], None]:
        return lambda _: self._typed(name, float(self.sliders[name].value))

    def _typed(self, name: str, value: float) -> None:
        """A slider or its number field sent `value`."""
        spec = _SPEC[name]
        assert spec.min is not None and spec.max is not None
        if getattr(self._syncing, "on", False):
            return
        if not math.isfinite(value) or _range_error(spec, value) is None:
            self._edit(name, value)  # (a non-finite value is refused with its error)
            return
        # Out of range: maybe a keystroke on the way to a valid number. Decide once it rests.
        timer = threading.Timer(CLAMP_AFTER_S, guarded(
            self._client, "Design not changed", self._clamp, self.message), (name, value))
        timer.daemon = True
        with self._clamp_lock:
            old = self._clamps.pop(name, None)
            if old is not None:
                old.cancel()
            self._clamps[name] = timer
        timer.start()

    def _clamp(self, name: str, typed: float) -> None:
        """`typed` (out of range) was the last value of `name`'s field `CLAMP_AFTER_S` ago."""
        with self._clamp_lock:  # (runs on its Timer's thread)
            if self._clamps.get(name) is threading.current_thread():
                del self._clamps[name]
        spec = _SPEC[name]
        assert spec.min is not None and spec.max is not None
        bound = min(max(typed, spec.min), spec.max)
        now = float(self.sliders[name].value)
        if now == typed:  # still in the field: the design and the field take the bound
            if getattr(self.design, name) == bound:
                self.sync_controls(self.design)
            else:
                self._edit(name, bound)
        elif now != bound or f"{bound:g}".startswith(f"{typed:g}"):
            return  # typed on (to a valid number, e.g. 3 then 35), or edited since
        # else the browser clamped the field to the bound when it lost focus
        text = f"{_range_error(spec, typed)}; set to {bound:g} {spec.unit}"
        note = self.field_notes[_GROUP[name]]  # at the field, not under "Design file"
        note.content = f"**Set to the nearest allowed value:** {md_escape(text)}"
        note.visible = True
        self._client.add_notification("Set to the nearest allowed value", text,
                                      color="yellow", auto_close_seconds=8.0)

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
        if self.on_preset is not None:
            self.on_preset()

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
        for note in self.field_notes.values():
            if note.visible:
                note.visible = False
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

    def show_feasibility(self, design: HandDesign, check: Interference) -> None:
        """Say beside the placement sliders which fingers of `design` overlap (`check` is its
        interference check; called from the CAD report's thread). A result for a design the
        editor has left is dropped."""
        if design != self.design:
            return
        notes = placement_notes(design, check)
        was_feasible, self._feasible = self._feasible, check.feasible
        if was_feasible and check.worst is not None:  # once, as the design becomes infeasible
            self._client.add_notification(
                "Fingers overlap", f"fingers {check.worst.first} and {check.worst.second} "
                "overlap: their placement folders say by how much and which way to move "
                "them; evaluation is refused and export asks first",
                color="yellow", auto_close_seconds=8.0)
        with self._client.atomic():
            for finger, handle in self.overlap_notes.items():
                text = notes.get(finger, "")
                # (the text is ours, finger names and numbers: nothing to escape)
                content = (f'<span style="color:#d0021b"><b>Infeasible:</b> '
                           f'{text}</span>' if text else "")
                if handle.content != content:
                    handle.content = content
                if handle.visible != bool(text):
                    handle.visible = bool(text)

    # ---- files -------------------------------------------------------------------------
    def _download(self) -> None:
        data = (json.dumps(self.design.to_json(), indent=2) + "\n").encode()
        self._client.send_file_download(safe_filename(self.design.name, ".json"), data,
                                         save_immediately=True)

    def _too_large(self, filename: str, size: int) -> None:
        self.show_error(f"{safe_filename(filename, '', 'upload')}: {size} bytes is too large "
                        f"for a design file; allowed: at most {MAX_UPLOAD_BYTES} bytes")

    def _upload(self, name: str, content: bytes) -> bool:
        """A whole uploaded file (on its own thread): load it, or show why not."""
        if len(content) > MAX_UPLOAD_BYTES:
            self._too_large(name, len(content))
            return False
        try:
            design = parse_design(content, source=safe_filename(name, "", "upload"))
        except StudioError as exc:
            self.show_error(str(exc))
            return False
        self.set_design(design)
        self.message.content = f"Loaded **{md_escape(design.name)}**."
        return True

    def show_error(self, text: str) -> None:
        self.message.content = f"**Not loaded:** {md_escape(text)}"
        self._client.add_notification("Design not changed", text, color="red",
                                      auto_close_seconds=8.0)


def _range_error(spec: ParameterSpec, value: float) -> str | None:
    """Why `value` is out of `spec`'s range (None: it is not)."""
    try:
        spec.check(value)
    except DesignError as exc:
        return str(exc)
    return None


def _custom(name: str) -> str:
    return "custom" if name in PRESETS else name
