"""CAD rebuild benchmark: every part of a design to triangle meshes, over circular resolutions."""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from studio.design import PRESETS, resolve_design
from studio.geometry.parts import DEFAULT_SEGMENTS, build_parts

__all__ = ["add_arguments", "measure", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--design", default="v5", help="preset or design file (default v5)")
    parser.add_argument("--repeats", type=int, default=30, help="rebuilds per resolution")
    parser.add_argument("--segments", type=int, nargs="+", default=[16, 24, 32, 48, 64],
                        help="circular resolutions to sweep")


def measure(design_ref: str = "v5", segments: int = DEFAULT_SEGMENTS, repeats: int = 30
            ) -> dict[str, float]:
    """Median / p90 wall time [ms] of build_parts + to_mesh of every part, and triangles."""
    design = resolve_design(design_ref) if design_ref not in PRESETS else PRESETS[design_ref]
    times, tris = [], 0
    build_parts(design, segments)  # warm-up: imports, thread pool
    for _ in range(repeats):
        t0 = time.perf_counter()
        parts = build_parts(design, segments)
        meshes = [p.to_mesh() for p in parts.values()]
        times.append((time.perf_counter() - t0) * 1e3)
        tris = sum(len(m.tri_verts) for m in meshes)
    arr = np.asarray(times)
    return {"median_ms": float(np.median(arr)), "p90_ms": float(np.percentile(arr, 90)),
            "triangles": int(tris)}


def run(args: argparse.Namespace) -> dict:
    base = measure(args.design, DEFAULT_SEGMENTS, args.repeats)
    sweep = []
    for n in args.segments:
        m = base if n == DEFAULT_SEGMENTS else measure(args.design, n, args.repeats)
        sweep.append({"segments": n, **{k: round(v, 2) for k, v in m.items()},
                      "ratio_to_default": round(m["median_ms"] / base["median_ms"], 3)})
    return {
        "design": args.design,
        "segments": DEFAULT_SEGMENTS,
        "median_ms": round(base["median_ms"], 2),
        "p90_ms": round(base["p90_ms"], 2),
        "triangles": base["triangles"],
        "repeats": args.repeats,
        "cpus": os.cpu_count(),
        "by_segments": sweep,
    }
