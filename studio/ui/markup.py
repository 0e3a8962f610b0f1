"""Escaping user text (design and run names, error messages) for viser's markdown panels.

viser renders GUI markdown with raw HTML enabled, so a design named `<img src=x>` would
become an element. Every piece of text that did not come from the studio's own source goes
through `md_escape` before it is put into markdown. Notifications (toasts) are plain text
in viser and need no escaping.
"""

from __future__ import annotations

import string

__all__ = ["md_escape"]

_PUNCT = frozenset(string.punctuation)  # CommonMark lets any ASCII punctuation be escaped


def md_escape(text: object) -> str:
    """`text` as inert markdown: it renders as exactly these characters, on one line.

    Every ASCII punctuation character gets a backslash (so no HTML tag, entity, link,
    emphasis, code span or table cell break can start), and line breaks become spaces.
    """
    out = []
    for ch in str(text):
        if ch in _PUNCT:
            out.append("\\" + ch)
        elif ch in "\r\n\t\v\f\x85\u2028\u2029":
            out.append(" ")
        elif ord(ch) < 32 or ord(ch) == 127:
            continue
        else:
            out.append(ch)
    return "".join(out)
