"""Refuse a large upload when it is announced, before its parts arrive.

viser's upload button sends a `FileTransferStartUpload` message (file name and
`size_bytes`) and then the file in 512 KiB `FileTransferPart` messages, which viser keeps
until all have come. `cap_uploads` puts a size check in front of viser's handler of the
start message for one tab: a refused upload gets no transfer state, so its parts are
dropped as they arrive (a client that lies about the size can buffer at most the cap plus
one WebSocket message, `studio.ui.origin.MAX_MESSAGE_BYTES`).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import viser
from viser import _messages

from studio.ui.actions import guarded

__all__ = ["cap_uploads"]


def cap_uploads(client: viser.ClientHandle, max_bytes: int,
                on_refused: Callable[[str, int], None]) -> None:
    """Refuse uploads over `max_bytes` from `client`; `on_refused(filename, size_bytes)`
    runs on its own thread (the check runs on viser's event loop)."""
    conn: Any = client._websock_connection  # viser keeps no public handle on it
    original = client.gui._handle_file_transfer_start  # type: ignore[attr-defined]
    refused = guarded(client, "Upload refused", on_refused)

    def start(client_id: Any, message: _messages.FileTransferStartUpload) -> None:
        size = message.size_bytes
        if isinstance(size, int) and 0 <= size <= max_bytes:
            original(client_id, message)
            return
        # Let the browser's progress notification and upload button finish (viser's client
        # waits for an acknowledgement of every byte); the parts that follow are dropped.
        total = size if isinstance(size, int) and size > 0 else 0
        conn.queue_message(_messages.FileTransferPartAck(
            source_component_uuid=message.source_component_uuid,
            transfer_uuid=message.transfer_uuid, transferred_bytes=total, total_bytes=total))
        # ... and take down its toast, which would otherwise say "File uploaded successfully"
        # (viser's client names it "upload-<transfer uuid>").
        conn.queue_message(_messages.RemoveNotificationMessage(
            uuid=f"upload-{message.transfer_uuid}"))
        threading.Thread(target=refused, args=(str(message.filename)[:200], size),
                         name="upload-refused", daemon=True).start()

    conn.unregister_handler(_messages.FileTransferStartUpload, original)
    conn.register_handler(_messages.FileTransferStartUpload, start)
