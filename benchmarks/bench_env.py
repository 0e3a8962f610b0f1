"""Task stepping benchmark: torch policy in the loop vs raw MuJoCo; writes results/env.json.

Run: `python benchmarks/bench_env.py` (same figures as `studio bench env --json`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from studio.bench import env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    env.add_arguments(parser)
    doc = env.run(parser.parse_args())
    out = Path(__file__).parent / "results" / "env.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(doc, indent=2))


if __name__ == "__main__":
    main()
