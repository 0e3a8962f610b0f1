"""Run one benchmark and keep its figures: `python benchmarks/run.py cad|env|ui [options]`.

Writes `benchmarks/results/NAME.json` (the same document `studio bench NAME --json` prints).
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

from studio.atomic import write_bytes_atomic
from studio.commands.bench import BENCHES, module_name
from studio.errors import StudioError


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in BENCHES:
        sys.exit(f"usage: run.py {{{','.join(BENCHES)}}} [options]")
    name = argv[0]
    module = importlib.import_module(module_name(name))
    parser = argparse.ArgumentParser(prog=f"run.py {name}", description=BENCHES[name])
    module.add_arguments(parser)
    try:
        doc = module.run(parser.parse_args(argv[1:]))
    except StudioError as exc:  # bad input, or a run stopped: one line, as `studio bench`
        print(f"run.py {name}: {exc}", file=sys.stderr)
        sys.exit(2)
    out = Path(__file__).parent / "results" / f"{name.replace('-', '_')}.json"
    write_bytes_atomic(out, (json.dumps(doc, indent=2) + "\n").encode())  # whole or not at all
    print(json.dumps(doc, indent=2))


if __name__ == "__main__":
    main()
