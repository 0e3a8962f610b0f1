"""Undo/redo history of one editor tab: a list of frozen designs and a cursor, behind a lock."""

from __future__ import annotations

import threading
import time

from studio.design import HandDesign

__all__ = ["History"]


class History:
    """Designs the user went through; consecutive changes of one slider merge into one step."""

    def __init__(self, design: HandDesign, merge_s: float = 1.0) -> None:
        self._items: list[HandDesign] = [design]
        self._cursor = 0
        self._lock = threading.Lock()
        self._merge_s = merge_s
        self._last_key: str | None = None
        self._last_t = 0.0

    @property
    def current(self) -> HandDesign:
        with self._lock:
            return self._items[self._cursor]

    def push(self, design: HandDesign, key: str | None = None) -> HandDesign:
        """Make `design` current. A push with the same `key` within `merge_s` (a slider
        being dragged) replaces the previous step instead of adding one."""
        now = time.monotonic()
        with self._lock:
            del self._items[self._cursor + 1:]
            merge = (key is not None and key == self._last_key
                     and now - self._last_t < self._merge_s and self._cursor > 0)
            if merge:
                self._items[self._cursor] = design
            elif design != self._items[self._cursor] or design.name != self._items[
                    self._cursor].name:
                self._items.append(design)
                self._cursor += 1
            self._last_key, self._last_t = key, now
            return self._items[self._cursor]

    def undo(self) -> HandDesign:
        with self._lock:
            self._cursor = max(0, self._cursor - 1)
            self._last_key = None
            return self._items[self._cursor]

    def redo(self) -> HandDesign:
        with self._lock:
            self._cursor = min(len(self._items) - 1, self._cursor + 1)
            self._last_key = None
            return self._items[self._cursor]
