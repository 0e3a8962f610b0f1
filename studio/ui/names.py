"""Safe download names: user-chosen design names never become paths."""

from __future__ import annotations

import re

__all__ = ["safe_filename"]

_BAD = re.compile(r"[^A-Za-z0-9_.-]+")


def safe_filename(name: str, suffix: str, fallback: str = "design") -> str:
    """`name` reduced to [A-Za-z0-9_.-] (at most 64 characters, no leading dots) + suffix."""
    stem = _BAD.sub("_", name).strip("._")[:64] or fallback
    return f"{stem}{suffix}"
