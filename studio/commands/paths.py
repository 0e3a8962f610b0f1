"""Path arguments of the sub-commands: `--out ''` is refused, not taken as the current folder.

argparse's `type=Path` turns an empty argument into `Path(".")`, so a sub-command reads such
arguments as text and converts them here, in its `run`, where the refusal is one line.
"""

from __future__ import annotations

import os
from pathlib import Path

from studio.errors import StudioError

__all__ = ["path_arg"]


def path_arg(value: str | os.PathLike[str] | None, flag: str) -> Path | None:
    """`value` as a Path (None stays None); an empty or blank one is a StudioError."""
    if value is None:
        return None
    if isinstance(value, Path):
        return value
    text = os.fspath(value)
    if not text.strip():
        raise StudioError(f"{flag} {text!r} is empty; give a file or folder path")
    return Path(text)
