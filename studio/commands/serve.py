"""`studio serve`: the browser design studio."""

from __future__ import annotations

import argparse
from pathlib import Path

from studio.design import resolve_design
from studio.errors import StudioError


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    p = sub.add_parser("serve", help=help_text, description=help_text)
    p.add_argument("--host", default="127.0.0.1",
                   help="interface to bind (default 127.0.0.1: this machine only); any other "
                        "address requires the access token printed at start "
                        "(docs/security.md)")
    p.add_argument("--port", type=int, default=8080,
                   help="port (default 8080); a port in use is an error; 0: any free port "
                        "(the URL printed at start names it)")
    p.add_argument("--open", action="store_true", help="open a browser tab")
    p.add_argument("--design", default="v5", help="design each new tab starts from")
    p.add_argument("--runs-dir", type=Path, default=Path("runs"),
                   help="folder of co-design search runs the runs panel lists and starts "
                        "runs in (default ./runs)")
    p.add_argument("--no-demo", action="store_true",
                   help="do not copy the shipped demo run into an empty --runs-dir (it is "
                        "copied once, on the first start with no run there)")
    p.add_argument("--eval-slots", type=int, default=None, metavar="N",
                   help="evaluations the server runs at once, all tabs together; the others "
                        "wait in a queue (default: one per CPU core)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if not 0 <= args.port < 65536:
        raise StudioError(f"--port {args.port} is not a port; allowed: 1-65535, or 0 for any "
                          f"free port")
    design = resolve_design(args.design)
    from studio.ui.app import serve

    if args.runs_dir.exists() and not args.runs_dir.is_dir():
        raise StudioError(f"--runs-dir {str(args.runs_dir)!r} is not a folder")
    if args.eval_slots is not None and args.eval_slots < 1:
        raise StudioError(f"--eval-slots {args.eval_slots} is not allowed; allowed: 1 or more")
    if not args.no_demo:
        import sys

        from studio.search.demo import install_demo

        for folder in install_demo(args.runs_dir):
            print(f"copied the demo run to {folder} (a finished search to look at; delete "
                  f"it when you like, it is not copied again)", file=sys.stderr)
    serve(args.host, args.port, args.open, design, runs_dir=args.runs_dir,
          eval_slots=args.eval_slots)
    return 0
