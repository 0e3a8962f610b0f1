"""`studio` command line: a dispatcher over the sub-commands of `_COMMANDS`."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from studio.commands.json_output import json_stdout
from studio.commands.usage import StudioParser
from studio.errors import StudioError
from studio.text import cut

__all__ = ["main", "parser"]

# Each sub-command lives in studio/commands/<name>.py with `add_parser(subparsers)` and
# `run(args) -> int`. Modules load lazily so `studio params` does not import torch or mujoco.
_COMMANDS: dict[str, str] = {
    "serve": "Serve the browser design studio (binds 127.0.0.1 unless told otherwise).",
    "params": "Print the design parameter spec and presets.",
    "export": "Export a design as STL / 3MF / GLB parts, MJCF, or a benchmark object mesh.",
    "objects": "List the 18 benchmark object instances: size, volume, density, mass, friction.",
    "evaluate": "Score a design's policy on the benchmark (AUC of success vs external force).",
    "compare": "Paired difference of M between two designs on the same episodes, with its SE.",
    "train": "Train, fine-tune or resume an expert policy for a design (PPO).",
    "gate": "Keep a residual policy's correction only on the instances where it beats its base.",
    "transfer": "Transfer a policy to another design through stepping stones.",
    "search": "Run, resume or background a co-design search (GA + policy transfer).",
    "runs": "List, show, rank and export the designs of search runs.",
    "bench": "Run a benchmark and print its figures:",  # studio.commands.bench adds the names
}


def parser() -> argparse.ArgumentParser:
    """The `studio` parser with every sub-command (tests walk it to find the `--json` ones)."""
    top = StudioParser(
        prog="studio", description=f"DASH Studio's command line: {' | '.join(_COMMANDS)}.",
        epilog="`studio COMMAND --help` lists a command's options.")
    sub = top.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, help_text in _COMMANDS.items():
        module = importlib.import_module(f"studio.commands.{name}")
        module.add_parser(sub, help_text)
    return top


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        if getattr(args, "json", False):  # stdout holds the JSON document and nothing else
            with json_stdout() as args.json_stream:
                return int(args.func(args) or 0)
        return int(args.func(args) or 0)
    except StudioError as exc:
        _error(args, str(exc))
        return 2
    except BrokenPipeError:  # output piped into `head` and closed early
        return 0
    except OSError as exc:  # a file the command could not read or write: one line, no trace
        where = f"{cut(str(exc.filename), 200)!r}: " if exc.filename else ""
        _error(args, f"{where}{exc.strerror or exc}")
        return 2
    except KeyboardInterrupt:
        print(f"studio {args.command}: interrupted", file=sys.stderr)
        return 130


MAX_ERROR_CHARS = 2000
"""Longest error line printed [characters]: a message carrying a huge name read from a file or
a store is cut (`studio.text.cut`), and one that is not valid UTF-8 is escaped."""


def _error(args: argparse.Namespace, message: str) -> None:
    line = cut(" ".join(message.split()), MAX_ERROR_CHARS)
    print(f"studio {args.command}: error: {line}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
