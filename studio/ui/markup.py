"""Escaping user text (design and run names, error messages) for viser's markdown panels.

viser renders GUI markdown with raw HTML enabled, so a design named `<img src=x>` would
become an element. Every piece of text that did not come from the studio's own source goes
through `md_escape` before it is put into markdown. Notifications (toasts) are plain text
in viser and need no escaping.
"""

from __future__ import annotations

import re
import string

__all__ = ["md_escape"]

_PUNCT = frozenset(string.punctuation)  # CommonMark lets any ASCII punctuation be escaped
_BREAKS = frozenset("\r\n\t\v\f\x85\u2028\u2029")
_BACKTICKS = re.compile(r"`+")


def _flat(text: object) -> str:
    """One line: line breaks as spaces, other control characters dropped."""
    return "".join(" " if ch in _BREAKS else ch for ch in str(text)
                   if ch in _BREAKS or not (ord(ch) < 32 or ord(ch) == 127))


def md_escape(text: object, code: bool = False) -> str:
    """`text` as inert markdown: it renders as exactly these characters, on one line.

    Every ASCII punctuation character gets a backslash (so no HTML tag, entity, link,
    emphasis, code span or table cell break can start), and line breaks become spaces.
    `code`: as an inline code span instead (monospace; a code span's content is never
    markup), fenced with more backticks than the text has in a row. Not for table cells
    (a `|` would end the cell).
    """
    flat = _flat(text)
    if code:
        if not flat:
            return ""
        fence = "`" * (max((len(m) for m in _BACKTICKS.findall(flat)), default=0) + 1)
        pad = " " if flat[0] in "` " or flat[-1] in "` " else ""
        return f"{fence}{pad}{flat}{pad}{fence}"
    return "".join("\\" + ch if ch in _PUNCT else ch for ch in flat)
