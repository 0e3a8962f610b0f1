"""Usage errors in one line: the option, the bad value, what is allowed, where to read more.

argparse answers a wrong choice or type with its usage block and a line that names the option
after it, and a misspelled option with the top-level usage. `StudioParser` (the class of the
`studio` parser and so of every sub-command's) answers every one of them in one line:

    studio export: error: --format 'stp' is not allowed (did you mean stl?); allowed: stl,
    3mf, glb, mjcf; see studio export --help

then exits with status 2, as every other bad input does.
"""

from __future__ import annotations

import argparse
import difflib
import re
from collections.abc import Iterable, Sequence
from typing import Any, NoReturn

__all__ = ["StudioParser"]

_CHOICE = re.compile(r"^argument (?P<opt>[^:]+): invalid choice: (?P<value>.+?) "
                     r"\(choose from (?P<allowed>.*)\)$", re.S)
_TYPE = re.compile(r"^argument (?P<opt>[^:]+): invalid (?P<type>\S+) value: (?P<value>.+)$",
                   re.S)
_REQUIRED = re.compile(r"^the following arguments are required: (?P<names>.+)$", re.S)
_ARGUMENT = re.compile(r"^argument (?P<opt>[^:]+): (?P<what>.+)$", re.S)
_TYPES = {"int": "an integer", "float": "a number"}


def _choices(allowed: str) -> list[str]:
    """argparse's "'a', 'b'" (3.11) or "a, b" (3.12+) as the names."""
    return [c.strip().strip("'\"") for c in allowed.split(",") if c.strip()]


def _hint(word: str, candidates: Iterable[str]) -> str:
    match = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean {match[0]}?)" if match else ""


def _option(opt: str) -> str:
    """argparse names an option by all its strings (`-k/--top`): keep the long one."""
    names = opt.split("/")
    return next((n for n in names if n.startswith("--")), names[0])


class StudioParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line, exit status 2."""

    def error(self, message: str) -> NoReturn:
        text = self._rewrite(" ".join(message.split()))
        self.exit(2, f"{self.prog}: error: {text}; see {self.prog} --help\n")

    def _rewrite(self, message: str) -> str:
        if m := _CHOICE.match(message):
            opt, value = _option(m["opt"]), m["value"].strip("'\"")
            allowed = _choices(m["allowed"])
            if not opt.startswith("-"):  # a sub-command's name (COMMAND, VERB, NAME)
                return (f"{opt.lower()} {value!r} is unknown{_hint(value, allowed)}; "
                        f"allowed: {', '.join(allowed)}")
            return (f"{opt} {value!r} is not allowed{_hint(value, allowed)}; allowed: "
                    f"{', '.join(allowed)}")
        if m := _TYPE.match(message):
            what = _TYPES.get(m["type"], f"a valid {m['type']} value")
            return f"{_option(m['opt'])} {m['value']} is not allowed; allowed: {what}"
        if m := _REQUIRED.match(message):
            names = [_option(n.strip()) for n in m["names"].split(",")]
            subs = {a.metavar: a for a in self._actions
                    if isinstance(a, argparse._SubParsersAction)}
            if len(names) == 1 and names[0] in subs:
                return (f"give a {names[0].lower()}; allowed: "
                        f"{', '.join(subs[names[0]].choices)}")
            named = [n if n.startswith("-") else f"argument {n}" for n in names]
            return f"missing {', '.join(named)} (required)"
        if m := _ARGUMENT.match(message):
            opt, what = _option(m["opt"]), m["what"]
            if what == "expected one argument":
                return f"{opt} needs a value"
            if what.startswith("expected "):
                return f"{opt} needs {what.removeprefix('expected ').replace('argument', 'value')}"
            return f"{opt}: {what}"
        return message

    def parse_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                   namespace: Any = None) -> argparse.Namespace:
        """As argparse's, with arguments no parser knows reported by the sub-command they
        were given to (its prog and options), not by the top-level parser."""
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            parser = self._chosen(ns)
            parser.error(parser._unknown(extras))
        return ns

    def _chosen(self, ns: argparse.Namespace) -> StudioParser:
        """The deepest sub-command parser `ns` was parsed by (self if none)."""
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                name = getattr(ns, action.dest, None)
                sub = action.choices.get(name) if name is not None else None
                if isinstance(sub, StudioParser):
                    return sub._chosen(ns)
        return self

    def _unknown(self, extras: list[str]) -> str:
        options = [o for a in self._actions for o in a.option_strings]
        first = next((e for e in extras if e.startswith("-")), None)
        if first is not None:
            opt = first.split("=", 1)[0]
            return f"unknown option {opt}{_hint(opt, options)}"
        return f"unexpected argument {extras[0]!r}"

