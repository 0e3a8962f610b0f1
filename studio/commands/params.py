"""`studio params`: the parameter spec and presets, as JSON or a table."""

from __future__ import annotations

import argparse

from studio.commands.json_output import print_json
from studio.design import PARAMETERS, PRESETS, spec_json


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    p = sub.add_parser("params", help=help_text, description=help_text)
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.json:
        print_json(args, spec_json())
        return 0
    names = list(PRESETS)
    head = f"{'parameter':<18}{'unit':<5}{'min':>7}{'max':>7}  " + "".join(f"{n:>8}" for n in names)
    print(head)
    for p in PARAMETERS:
        if p.choices:
            lo, hi = "", ""
        else:
            lo, hi = f"{p.min:g}", f"{p.max:g}"
        vals = "".join(f"{str(PRESETS[n].parameters()[p.name]):>8}" for n in names)
        print(f"{p.name:<18}{p.unit:<5}{lo:>7}{hi:>7}  {vals}")
    return 0
