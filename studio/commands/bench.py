"""`studio bench NAME`: run a benchmark from studio.bench and print its figures."""

from __future__ import annotations

import argparse
import importlib

from studio.commands.json_output import print_json

BENCHES = {
    "cad": "full rebuild of every part to triangle meshes, and how it grows with resolution",
    "feasibility": "feasible fraction of random in-box designs and the time of one "
                    "interference check",
    "env": "batched task stepping with a torch policy against raw MuJoCo stepping",
    "evaluate": "the metric's fast force sweep (end levels, then bisection) against every "
                "level simulated, on the four presets: steps and wall-time ratios, M of both, "
                "non-monotone cells",
    "planner": "a new design's candidate-grasp trials on one thread against several: "
               "speed-up, identical trials",
    "ui": "slider change in headless Chromium -> updated CAD meshes sent to the browser",
    "gallery": "a 500-design run store: new best design committed -> its gallery card in "
               "headless Chromium",
    "transfer": "env steps to reach the pool threshold q: transfer from v5 against scratch",
    "search": "what a co-design run found: cost per stage, top designs confirmed and paired "
              "against the seeds, where other presets would rank",
    "search-quality": "each proposer (ga, bo) at the same wall budget from the same seeds: "
                      "the best design's held-out paired difference to v5 against wall time, "
                      "designs per hour, episodes per design",
}


def module_name(bench: str) -> str:
    """The studio.bench module of benchmark `bench` (a dash in a name is an underscore)."""
    return f"studio.bench.{bench.replace('-', '_')}"


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    help_text = f"{help_text} {', '.join(BENCHES)}."
    p = sub.add_parser("bench", help=help_text, description=help_text)
    names = p.add_subparsers(dest="bench", metavar="NAME")
    names.required = True
    for name, desc in BENCHES.items():
        q = names.add_parser(name, help=desc, description=desc)
        q.add_argument("--json", action="store_true", help="print the figures as JSON")
        module = importlib.import_module(module_name(name))
        module.add_arguments(q)
        q.set_defaults(func=_runner(module))


def _runner(module):  # type: ignore[no-untyped-def]
    def run(args: argparse.Namespace) -> int:
        doc = module.run(args)
        if args.json:
            print_json(args, doc)
        else:
            for key, value in doc.items():
                print(f"{key}: {value}")
        return 0

    return run
