"""CAD benchmark: full rebuild of every part to triangle meshes; writes results/cad.json.

Run: `python benchmarks/bench_cad.py` (same figures as `studio bench cad --json`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from studio.bench import cad


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    cad.add_arguments(parser)
    doc = cad.run(parser.parse_args())
    out = Path(__file__).parent / "results" / "cad.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(doc, indent=2))


if __name__ == "__main__":
    main()
