"""The editor's answers to what a tab sends, driven by a raw WebSocket client: numbers typed
outside a parameter's range (set to the bound once the field rests, and said so) and design
uploads (a refused file's "uploaded successfully" toast is taken down before it could show)."""

from __future__ import annotations

import json
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field

from viser import _messages
from ws_helpers import open_tab, send, wait_for

from studio.design import PRESETS
from studio.ui.editor import CLAMP_AFTER_S

STUDIO_OPTIONS = {"physics": False}
"""The module's `studio` (tests/conftest.py): no physics, an empty runs folder."""


@dataclass
class Typing:
    """What the editor of a tab made of the values typed into it."""

    typed: list[tuple[str, float]] = field(default_factory=list)
    """(slider, value) of every value the editor has handled."""
    clamps: list[threading.Timer] = field(default_factory=list)
    """Every clamp the editor scheduled (a value out of range, decided once it rests)."""
    last: dict[str, float] = field(default_factory=dict)
    """The value last sent to each slider."""


@contextmanager
def tab(studio):
    """A tab's session over a raw WebSocket, with the notifications it was sent."""
    with open_tab(studio) as (conn, session):
        notes: list[tuple[str, str, str]] = []
        client = session.client
        show = client.add_notification

        def record(title, body, *args, **kwargs):
            notes.append((title, body, kwargs.get("color", "")))
            return show(title, body, *args, **kwargs)

        client.add_notification = record  # type: ignore[method-assign]
        editor, typing = session.editor, Typing()
        handle = editor._typed

        def typed(name: str, value: float) -> None:
            handle(name, value)
            typing.clamps.extend(t for t in editor._clamps.values() if t not in typing.clamps)
            typing.typed.append((name, value))

        editor._typed = typed  # type: ignore[method-assign]
        session.typing = typing
        yield conn, session, notes


def type_into(conn, session, name: str, *values: float, gap_s: float = 0.05) -> None:
    """What the number field beside slider `name` sends while one types: a value a keystroke,
    `gap_s` [s] apart (faster than `CLAMP_AFTER_S`: keystrokes, not a field at rest)."""
    assert gap_s < CLAMP_AFTER_S
    uuid = session.editor.sliders[name]._impl.uuid
    for v in values:
        send(conn, {"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": v}})
        session.typing.last[name] = v
        time.sleep(gap_s)


def rest(session) -> None:
    """Wait until the editor has handled the last value typed into each field and decided
    every clamp it scheduled (each field has rested `CLAMP_AFTER_S`)."""
    typing = session.typing
    wait_for(lambda: all(typed in typing.typed for typed in typing.last.items()), 10,
             f"the editor to handle {typing.last}")
    for timer in list(typing.clamps):
        timer.join(10)
        assert not timer.is_alive(), "a clamp did not decide in 10 s"


# ---- typed values ---------------------------------------------------------------------------
def test_a_value_left_above_the_range_is_set_to_the_bound_and_said(studio):
    with tab(studio) as (conn, session, notes):
        editor = session.editor
        type_into(conn, session, "proximal_length", 8, 80)  # "80", then Enter
        # Until the field rests, nothing is decided, and nothing false is said.
        assert session.history.current.proximal_length == 45 and not notes
        rest(session)
        assert session.history.current.proximal_length == 55
        assert editor.sliders["proximal_length"].value == 55  # the field shows it too
        text = ("parameter 'proximal_length' = 80 is out of range; allowed range [35, 55] mm; "
                "set to 55 mm")
        assert notes == [("Set to the nearest allowed value", text, "yellow")]
        # Said at the field, in its folder, not under "Design file".
        note = editor.field_notes["Phalanges"]
        assert note.visible and note.content.replace("\\", "") == (
            f"**Set to the nearest allowed value:** {text}")
        assert editor.message.content == ""
        # Once more from the bound: the design stays, the field comes back to it.
        type_into(conn, session, "proximal_length", 70)
        rest(session)
        assert session.history.current.proximal_length == 55
        assert editor.sliders["proximal_length"].value == 55
        assert len(notes) == 2 and "= 70 is out of range" in notes[1][1]


def test_the_browsers_own_clamp_on_leaving_the_field_is_said_too(studio):
    with tab(studio) as (conn, session, notes):
        type_into(conn, session, "distal_length", 9, 90, 45)  # 90, then focus leaves: 45
        rest(session)
        assert session.history.current.distal_length == 45
        ((title, body, _),) = notes
        assert body.endswith("= 90 is out of range; allowed range [25, 45] mm; set to 45 mm")


def test_keystrokes_on_the_way_to_a_valid_number_say_nothing(studio):
    with tab(studio) as (conn, session, notes):
        type_into(conn, session, "palm_width", 8, 80)  # 8 is below [69, 99]; 80 is fine
        type_into(conn, session, "proximal_length", 3, 35)  # 3 is below [35, 55]; 35 is the bound
        rest(session)
        design = session.history.current
        assert (design.palm_width, design.proximal_length) == (80, 35)
        assert notes == [] and session.editor.message.content == ""


def test_undo_after_a_clamp_returns_to_the_design_before(studio):
    with tab(studio) as (conn, session, notes):
        type_into(conn, session, "finger_width", 240)
        rest(session)
        assert session.history.current.finger_width == 24
        session.editor._history_action("undo")
        assert session.history.current == PRESETS["v5"]
        assert session.editor.sliders["finger_width"].value == PRESETS["v5"].finger_width


# ---- uploads --------------------------------------------------------------------------------
def upload(conn, session, content: bytes, transfer: str, parts: int = 1) -> None:
    uuid = session.editor.upload._impl.uuid
    send(conn, {"type": "FileTransferStartUpload", "source_component_uuid": uuid,
                "transfer_uuid": transfer, "filename": f"{transfer}.json",
                "mime_type": "application/json", "part_count": parts,
                "size_bytes": len(content)})
    step = -(-len(content) // parts) if parts else 0
    for i in range(parts):
        send(conn, {"type": "FileTransferPart", "source_component_uuid": uuid,
                    "transfer_uuid": transfer, "part_index": i,
                    "content": content[i * step:(i + 1) * step]})


def test_a_refused_upload_loses_its_toast_before_the_last_acknowledgement(studio):
    with tab(studio) as (conn, session, notes):
        receiver = session.editor.uploads
        sent: list[object] = []
        queue = receiver._conn.queue_message

        def spy(message):
            if isinstance(message, (_messages.FileTransferPartAck,
                                    _messages.RemoveNotificationMessage)):
                sent.append(message)
            return queue(message)

        receiver._conn.queue_message = spy
        doc = PRESETS["v6"].to_json()
        doc["parameters"]["palm_width"] = 500
        bad = json.dumps(doc).encode()
        upload(conn, session, bad, "t-bad", parts=2)
        wait_for(lambda: len(sent) == 3)
        first, remove, last = sent
        assert isinstance(first, _messages.FileTransferPartAck)
        assert first.transferred_bytes < first.total_bytes == len(bad)
        assert isinstance(remove, _messages.RemoveNotificationMessage)
        assert remove.uuid == "upload-t-bad"
        assert isinstance(last, _messages.FileTransferPartAck)
        assert last.transferred_bytes == last.total_bytes == len(bad)
        assert session.history.current == PRESETS["v5"]
        assert [n[0] for n in notes] == ["Design not changed"]
        assert "'palm_width' = 500 is out of range" in notes[0][1]
        assert not receiver.in_flight and not session.client.gui._current_file_upload_states
        # An empty file is refused alike; a good one is taken, and keeps its toast.
        sent.clear()
        upload(conn, session, b"", "t-empty", parts=0)
        wait_for(lambda: len(sent) == 2)
        assert isinstance(sent[0], _messages.RemoveNotificationMessage)
        sent.clear()
        good = json.dumps(PRESETS["v6"].to_json()).encode()
        upload(conn, session, good, "t-good")
        wait_for(lambda: session.history.current == PRESETS["v6"])
        wait_for(lambda: len(sent) == 1)
        assert isinstance(sent[0], _messages.FileTransferPartAck)
        assert sent[0].transferred_bytes == len(good)


def test_an_upload_that_sends_more_than_it_announced_is_dropped(studio):
    with tab(studio) as (conn, session, notes):
        receiver = session.editor.uploads
        uuid = session.editor.upload._impl.uuid
        send(conn, {"type": "FileTransferStartUpload", "source_component_uuid": uuid,
                    "transfer_uuid": "t-lie", "filename": "lie.json",
                    "mime_type": "application/json", "part_count": 2, "size_bytes": 10})
        wait_for(lambda: receiver.in_flight)
        send(conn, {"type": "FileTransferPart", "source_component_uuid": uuid,
                    "transfer_uuid": "t-lie", "part_index": 0, "content": b"x" * 100})
        wait_for(lambda: not receiver.in_flight)
        assert session.history.current == PRESETS["v5"]
