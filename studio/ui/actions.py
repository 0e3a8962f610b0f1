"""Every UI callback ends in a result or a one-line error: `guarded` wraps a callback.

A StudioError shows its own message; any other exception shows `internal error: TYPE:
message` (one line) and logs the full traceback on the server log (logger `studio.ui`).
The message goes to a red notification of the tab and, when given, to a markdown status
handle of the panel (replacing whatever it said before, e.g. "Starting run...").
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from typing import Any, ParamSpec, TypeVar

from studio.errors import StudioError
from studio.ui.markup import md_escape

__all__ = ["MAX_MESSAGE_CHARS", "error_line", "guarded", "log", "report_error"]

log = logging.getLogger("studio.ui")
"""The server log of the UI (tracebacks of unexpected errors)."""
MAX_MESSAGE_CHARS = 300
"""Longest error line shown to the user [characters]."""

P = ParamSpec("P")
R = TypeVar("R")


def error_line(exc: BaseException) -> str:
    """The one line a user sees for `exc`."""
    if isinstance(exc, StudioError):
        text = str(exc)
    else:
        text = f"internal error: {type(exc).__name__}: {exc}".rstrip(": ")
    text = " ".join(text.split())  # one line
    text = text.encode("utf-8", "backslashreplace").decode("utf-8")  # "\ud800" kills a socket
    if len(text) > MAX_MESSAGE_CHARS:
        text = text[:MAX_MESSAGE_CHARS - 3] + "..."
    return text


def report_error(client: Any, title: str, text: str, status: Any = None) -> None:
    """Show `text` under `title`: a red notification, and the status markdown if given."""
    try:
        if status is not None:
            status.content = f"**{md_escape(title)}:** {md_escape(text)}"
        client.add_notification(title, text, color="red", auto_close_seconds=8.0)
    except Exception:  # the tab may be gone; the log still has it
        log.exception("could not show an error to the tab: %s: %s", title, text)


def guarded(client: Any, title: str, fn: Callable[P, R],
            status: Any = None) -> Callable[P, R | None]:
    """`fn`, reporting what it raises to the tab (`title`: what did not happen).

    Use it for every GUI callback, and for every function a callback hands to a thread or
    executor (whose exceptions would otherwise vanish). Returns None when `fn` raised.
    """

    @functools.wraps(fn)
    def run(*args: P.args, **kwargs: P.kwargs) -> R | None:
        try:
            return fn(*args, **kwargs)
        except StudioError as exc:
            log.info("%s: %s", title, exc)
            report_error(client, title, error_line(exc), status)
        except Exception as exc:  # the point: nothing ends silently
            log.exception("%s: unexpected error in %s", title,
                          getattr(fn, "__qualname__", repr(fn)))
            report_error(client, title, error_line(exc), status)
        return None

    return run
