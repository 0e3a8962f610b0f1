"""Interference benchmark: how many random in-box designs are feasible and how long one
check takes (uncached)."""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from studio.design import FINGERTIPS, PRESETS, SEARCH_NAMES, HandDesign
from studio.geometry.interference import Interference, interference

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--designs", type=int, default=300,
                        help="random designs, uniform in the normalized box (default 300)")
    parser.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")


def _timed(design: HandDesign) -> tuple[float, float, Interference]:
    """(wall ms, CPU ms of the process, result) of one uncached check."""
    t0, c0 = time.perf_counter(), time.process_time()
    result = interference(design, cache=False)
    return (time.perf_counter() - t0) * 1e3, (time.process_time() - c0) * 1e3, result


def run(args: argparse.Namespace) -> dict:
    rng = np.random.default_rng(args.seed)
    designs = [HandDesign.from_normalized(rng.random(len(SEARCH_NAMES)),
                                          fingertip=FINGERTIPS[k % 3], name=f"random{k}")  # type: ignore[arg-type]
               for k in range(args.designs)]
    times, cpu, feasible, at_rest, volumes = [], [], 0, 0, []
    for d in designs:
        ms, cpu_ms, res = _timed(d)
        times.append(ms)
        cpu.append(cpu_ms)
        feasible += res.feasible
        at_rest += not any(o.abduction_deg == 0.0 for o in res.overlaps)
        if res.worst is not None:
            volumes.append(res.worst.volume_mm3)
    presets = {k: _timed(d) for k, d in PRESETS.items()}
    n = len(designs)
    return {
        "designs": n,
        "seed": args.seed,
        "feasible_fraction": round(feasible / n, 4),
        "feasible_at_rest_fraction": round(at_rest / n, 4),
        "worst_overlap_mm3_median": round(float(np.median(volumes)), 1) if volumes else None,
        "check_ms_median": round(float(np.median(times)), 2),
        "check_ms_p90": round(float(np.percentile(times, 90)), 2),
        "check_cpu_ms_median": round(float(np.median(cpu)), 2),
        "preset_check_ms": {k: round(v[0], 2) for k, v in presets.items()},
        "preset_check_cpu_ms": {k: round(v[1], 2) for k, v in presets.items()},
        "presets_feasible": all(v[2].feasible for v in presets.values()),
        "cpus": os.cpu_count(),
    }
