"""Grasp planner benchmark: a new design's candidate-grasp trials, one thread against several.

Before a design's scripted grasp (and so any policy over it) can run, `choose_grasps` tries
every candidate grasp of each of the 18 instances in simulation. That is a fixed cost of every
design a search screens. The instances run side by side on threads (one serial rollout each),
so the result is the same whatever the thread count. This bench runs the trials of `--designs`
perturbed copies of a preset serially and threaded, alternating, with the in-memory cache
cleared before each, and reports the wall-time ratio (median over designs) and whether every
trial of every instance came out the same.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict
from typing import Any

import numpy as np

from studio.design import HandDesign, resolve_design
from studio.errors import StudioError

__all__ = ["add_arguments", "measure", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--design", default="v5", help="preset or design file (default v5)")
    parser.add_argument("--designs", type=int, default=3,
                        help="perturbed copies of the design to plan for (default 3)")
    parser.add_argument("--candidates", choices=("grasp", "poses"), default="grasp",
                        help="candidate set: the benchmark's (grasp, default) or the goal "
                             "poses' superset")
    parser.add_argument("--threads", type=int, default=2, help="threads (default 2)")


def measure(design_ref: str = "v5", designs: int = 3, candidates: str = "grasp",
            threads: int = 2) -> dict[str, Any]:
    """The figures `studio bench planner --json` prints."""
    import time

    from studio.policies import scripted

    if designs < 1 or threads < 1:
        raise StudioError(f"--designs {designs} and --threads {threads}: each must be >= 1")
    base = resolve_design(design_ref)
    rng = np.random.default_rng(0)
    walls: dict[str, list[float]] = {"serial": [], "threaded": []}
    identical = True
    for k in range(designs):
        x = base.normalized()
        unit = np.clip(x + rng.normal(0.0, 0.03, x.shape), 0.0, 1.0)
        design = HandDesign.from_normalized(unit, fingertip=base.fingertip, name=f"probe{k}")
        out = {}
        for side, n in (("serial", 1), ("threaded", threads)):
            scripted._MEMORY.clear()
            t0 = time.perf_counter()
            out[side] = scripted.choose_grasps(design, nthread=n, candidates=candidates)
            walls[side].append(time.perf_counter() - t0)
        identical &= [asdict(c) for c in out["serial"]] == [asdict(c) for c in out["threaded"]]
    scripted._MEMORY.clear()
    ratios = [s / t for s, t in zip(walls["serial"], walls["threaded"], strict=True)]
    return {
        "design": base.name, "designs": designs, "candidates": candidates, "threads": threads,
        "serial_wall_s": round(float(np.median(walls["serial"])), 2),
        "threaded_wall_s": round(float(np.median(walls["threaded"])), 2),
        "speedup": round(float(np.median(ratios)), 3),
        "speedup_per_design": [round(r, 3) for r in ratios],
        "identical": bool(identical),
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    return measure(args.design, args.designs, args.candidates, args.threads)
