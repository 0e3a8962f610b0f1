"""Text that came from a file, a store or the browser: valid Unicode checked, long values cut.

JSON's `\\u` escapes can spell a lone surrogate (`"\\ud800"`): valid JSON, a Python string, but
not text UTF-8 can encode, so it breaks whatever prints, writes or sends it later (a terminal,
an MJCF name, the browser's socket). Every JSON document the studio reads from a user passes
`check_text` where it is decoded. A name or message read back from a store may be as long as
its writer made it; `cut` shortens it for a line of output.
"""

from __future__ import annotations

from typing import Any

from studio.errors import StudioError

__all__ = ["MAX_SHOWN_CHARS", "check_text", "cut", "invalid_string", "short"]

MAX_SHOWN_CHARS = 80
"""Longest name or message from a file or store printed whole; longer ones are cut."""


def _valid(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def short(value: object, limit: int = 40) -> str:
    """repr of `value` (a surrogate shows escaped, `\\ud800`) cut to `limit` characters."""
    text = repr(value)
    if not _valid(text):
        text = text.encode("utf-8", "backslashreplace").decode("utf-8")
    return text if len(text) <= limit else text[:limit] + "..."


def cut(text: str, limit: int = MAX_SHOWN_CHARS) -> str:
    """`text` itself when it has at most `limit` characters, else its start and its length;
    a lone surrogate shows escaped, so the result always encodes as UTF-8."""
    if not _valid(text):
        text = text.encode("utf-8", "backslashreplace").decode("utf-8")
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text):,} characters)"


def invalid_string(value: Any) -> str | None:
    """The first string in a decoded JSON value (keys included) that is not valid Unicode
    (holds a lone surrogate), as a short ASCII repr; None when every string is valid."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, str):
            if not _valid(v):
                return short(v)
        elif isinstance(v, dict):
            stack.extend(v.keys())
            stack.extend(v.values())
        elif isinstance(v, (list, tuple)):
            stack.extend(v)
    return None


def check_text(value: Any, where: str, error: type[StudioError] = StudioError) -> None:
    """Raise `error` (one line naming `where` and the string) when a string in `value` is not
    valid Unicode text."""
    bad = invalid_string(value)
    if bad is not None:
        raise error(f"{where}: the text {bad} is not valid Unicode (a lone surrogate, which "
                    f"UTF-8 cannot encode); allowed: UTF-8 text")
