"""Uploads of one tab: refused early when too large, and a refused file gets no "uploaded
successfully" toast.

viser's upload button sends a `FileTransferStartUpload` message (file name, `size_bytes`,
`part_count`), then the file in 512 KiB `FileTransferPart` messages, each acknowledged with a
`FileTransferPartAck`. The browser shows a toast, `upload-<transfer uuid>`, with a progress bar
that turns into a green "File uploaded successfully." at the last acknowledgement; viser sends
that one before any callback has seen the file.

`UploadReceiver` takes the transfers of one button out of viser's hands: their parts are
buffered here (one transfer at a time, at most the cap), the whole file goes to `on_file` on
its own thread, and the last acknowledgement is sent only once `on_file` has answered. A
refused file first has its toast taken down (the browser's later update of a removed toast
does nothing), so the tab shows only the studio's error. An upload announced over the cap is
refused before its parts arrive (they are dropped as they come: a client that lies about the
size can buffer at most the cap plus one WebSocket message,
`studio.ui.origin.MAX_MESSAGE_BYTES`). Other upload buttons of the tab keep viser's handling,
behind the same cap.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import viser
from viser import _messages

from studio.ui.actions import guarded, log

__all__ = ["UploadReceiver"]


@dataclass
class _Transfer:
    """One upload in flight."""

    uuid: str
    """viser's transfer uuid (the browser's toast is `upload-<uuid>`)."""
    name: str
    """The file name the browser sent (at most 200 characters)."""
    size: int
    """Announced size [bytes]."""
    part_count: int
    """Announced number of parts."""
    parts: dict[int, bytes] = field(default_factory=dict)
    received: int = 0
    """Bytes received so far."""


class UploadReceiver:
    """Receives `button`'s uploads from `client` and caps every upload of the tab."""

    def __init__(self, client: viser.ClientHandle, button: viser.GuiUploadButtonHandle,
                 max_bytes: int, on_file: Callable[[str, bytes], bool],
                 on_too_large: Callable[[str, int], None]) -> None:
        """`on_file(name, content)` gets each whole file of `button` on its own thread and
        returns whether it took it (a refusal shows its own error); `on_too_large(name,
        size_bytes)` runs on its own thread for an upload announced over `max_bytes` (the
        checks run on viser's event loop). viser's `button.value` and `on_upload` callbacks
        are not used."""
        self._client = client
        self._conn: Any = client._websock_connection  # viser keeps no public handle on it
        self._uuid = button._impl.uuid
        self._max_bytes = max_bytes
        self._on_file = guarded(client, "Upload not received", on_file)
        self._too_large = guarded(client, "Upload refused", on_too_large)
        self._lock = threading.Lock()
        self._current: _Transfer | None = None
        self._original = client.gui._handle_file_transfer_start  # type: ignore[attr-defined]
        self._conn.unregister_handler(_messages.FileTransferStartUpload, self._original)
        self._conn.register_handler(_messages.FileTransferStartUpload, self._start)
        # viser's own part handler ignores the transfers it never started (these).
        self._conn.register_handler(_messages.FileTransferPart, self._part)

    @property
    def in_flight(self) -> bool:
        """Whether a transfer of the button is being received (tests read it)."""
        return self._current is not None

    # ---- on viser's event loop --------------------------------------------------------------
    def _start(self, client_id: Any, message: _messages.FileTransferStartUpload) -> None:
        size, count = message.size_bytes, message.part_count
        fits = isinstance(size, int) and 0 <= size <= self._max_bytes
        if fits and message.source_component_uuid != self._uuid:
            self._original(client_id, message)
            return
        name = str(message.filename)[:200]
        if not fits or not isinstance(count, int) or not 0 <= count <= max(size, 1):
            total = size if isinstance(size, int) and size > 0 else 0
            self._finish_refused(message.source_component_uuid, message.transfer_uuid, total)
            self._run(self._too_large, name, size if isinstance(size, int) else -1)
            return
        transfer = _Transfer(str(message.transfer_uuid), name, size, count)
        with self._lock:
            self._current = transfer  # a new upload of the button replaces an unfinished one
        if count == 0:  # an empty file has no parts
            self._run(self._deliver, transfer)

    def _part(self, client_id: Any, message: _messages.FileTransferPart) -> None:
        with self._lock:
            t = self._current
            if t is None or message.transfer_uuid != t.uuid:
                return
            index = message.part_index
            if not isinstance(index, int) or not 0 <= index < t.part_count or index in t.parts:
                return
            content = bytes(message.content)
            if t.received + len(content) > t.size:  # more than announced: drop it all
                self._current = None
                log.warning("upload %r sent more than its %d bytes; dropped", t.name, t.size)
                self._finish_refused(self._uuid, t.uuid, t.size)
                return
            t.parts[index] = content
            t.received += len(content)
            done = len(t.parts) == t.part_count
            if done:
                self._current = None
        if done:
            self._run(self._deliver, t)
        else:
            self._ack(self._uuid, t.uuid, t.received, t.size)

    # ---- replies ----------------------------------------------------------------------------
    def _deliver(self, t: _Transfer) -> None:
        content = b"".join(t.parts[i] for i in range(t.part_count))
        accepted = False
        try:
            if len(content) != t.size:
                log.warning("upload %r: %d bytes received, %d announced; dropped", t.name,
                            len(content), t.size)
            else:
                accepted = self._on_file(t.name, content) is True
        finally:
            if accepted:
                self._ack(self._uuid, t.uuid, t.size, t.size)
            else:
                self._finish_refused(self._uuid, t.uuid, t.size)

    def _finish_refused(self, component: Any, transfer: Any, total: int) -> None:
        """Take the browser's upload toast down, then let its upload button finish (viser's
        client waits for an acknowledgement of every byte)."""
        self._conn.queue_message(_messages.RemoveNotificationMessage(uuid=f"upload-{transfer}"))
        self._ack(component, transfer, total, total)

    def _ack(self, component: Any, transfer: Any, done: int, total: int) -> None:
        self._conn.queue_message(_messages.FileTransferPartAck(
            source_component_uuid=component, transfer_uuid=transfer, transferred_bytes=done,
            total_bytes=total))

    def _run(self, fn: Callable[..., object], *args: object) -> None:
        target = guarded(self._client, "Upload not received", fn)
        threading.Thread(target=target, args=args, name="upload", daemon=True).start()
