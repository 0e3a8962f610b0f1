"""Pack a finished search run as the studio's demo: `python scripts/pack_demo.py RUN_DIR
[--name standard] [--top 5]` writes `studio/demo/NAME/` (the run's store and the policy files
of its best TOP pool designs), which `studio serve` copies into an empty runs folder."""

from __future__ import annotations

import argparse
import json

from studio.search.demo import DEMO_DIR, pack_demo


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("run_dir")
    p.add_argument("--name", default="demo-standard", help="the demo run's folder name")
    p.add_argument("--top", type=int, default=5, help="pool designs whose policies ship")
    args = p.parse_args()
    doc = pack_demo(args.run_dir, DEMO_DIR / args.name, args.top)
    print(json.dumps(doc, indent=2))


if __name__ == "__main__":
    main()
