"""`--json` output: the command's one JSON document is all its stdout holds.

While a `--json` command runs, whatever else would reach stdout (viser's banner, a library's
print, a child process, C code writing to file descriptor 1) goes to stderr instead; the
document is written to the real stdout, which `json_stdout` keeps aside.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
from collections.abc import Iterator
from typing import Any, TextIO

__all__ = ["json_stdout", "print_json"]


@contextlib.contextmanager
def json_stdout() -> Iterator[TextIO]:
    """Send stdout to stderr while inside; yields the real stdout for the JSON document.

    When `sys.stdout` is the process's file descriptor 1, the descriptor itself is pointed at
    stderr (so child processes and C libraries follow); otherwise (a test's captured stdout)
    only `sys.stdout` is swapped."""
    real = sys.stdout
    try:
        fd_level = real.fileno() == 1
    except (AttributeError, ValueError, io.UnsupportedOperation):
        fd_level = False
    real.flush()
    if not fd_level:
        sys.stdout = sys.stderr
        try:
            yield real
        finally:
            sys.stdout = real
        return
    saved = os.dup(1)
    os.dup2(2, 1)
    out = os.fdopen(saved, "w", encoding=real.encoding or "utf-8", closefd=False)
    sys.stdout = sys.stderr
    try:
        yield out
    finally:
        sys.stdout = real
        sys.stderr.flush()
        out.flush()
        os.dup2(saved, 1)
        os.close(saved)


def print_json(args: argparse.Namespace, doc: Any) -> None:
    """Print `doc` as the command's JSON document (to the stdout `json_stdout` kept aside,
    which `studio.cli.main` puts in `args.json_stream`)."""
    stream = getattr(args, "json_stream", None) or sys.stdout
    stream.write(json.dumps(doc, indent=2) + "\n")
    stream.flush()
