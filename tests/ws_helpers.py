"""A tab of the studio over a raw WebSocket (the `websockets` package viser uses), for tests
that drive the server as the page would, without a browser."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import msgspec
import viser
from conftest import wait_for
from websockets.sync.client import connect

__all__ = ["PROTOCOL", "open_tab", "send", "wait_for"]

PROTOCOL = [f"viser-v{viser.__version__}"]


def send(conn: Any, message: dict) -> None:
    conn.send(msgspec.msgpack.encode(message))


@contextmanager
def open_tab(studio: Any) -> Iterator[tuple[Any, Any]]:
    """(connection, session) of a new tab of `studio`, the only one open; closed after."""
    with connect(f"ws://127.0.0.1:{studio.port}/", subprotocols=PROTOCOL,
                 open_timeout=10) as conn:
        # What viser's page sends first: its camera (viser opens the tab's session on it).
        send(conn, {"type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0),
                    "position": (0.0, 0.0, 1.0), "fov": 1.0, "near": 0.01, "far": 100.0,
                    "image_height": 600, "image_width": 800, "look_at": (0.0, 0.0, 0.0),
                    "up_direction": (0.0, 0.0, 1.0)})
        wait_for(lambda: len(studio.sessions) == 1, what="the tab's session")
        (session,) = studio.sessions.values()
        yield conn, session
    wait_for(lambda: not studio.sessions, what="the tab to close")
