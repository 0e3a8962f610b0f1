"""UI latency benchmark: slider change in a real browser -> updated CAD meshes sent to it.

The server times each rebuild from the moment the slider's update reaches it to the moment
the new meshes are flushed to the browser. The baseline, measured in the same run, is the bare
CAD rebuild (`build_parts` + `to_mesh`) of the same designs.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from studio.design import PRESETS

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--changes", type=int, default=40, help="slider changes to time")


def run(args: argparse.Namespace) -> dict:
    from studio.geometry.parts import build_parts
    from studio.ui.app import Studio
    from studio.ui.browser import headless_page, number_field

    values = [45.0 + 5.0 * np.sin(k) for k in range(args.changes)]
    studio = Studio(port=0)
    try:
        with headless_page(f"http://127.0.0.1:{studio.port}") as page:
            page.wait_for_function("document.querySelectorAll('[role=slider]').length > 5")
            # The sliders show before the tab's session is registered (the end of connect).
            end = time.monotonic() + 30
            while not studio.sessions and time.monotonic() < end:
                time.sleep(0.02)
            (session,) = studio.sessions.values()
            session.cad.idle(30)
            field = number_field(page, "Phalanges", "proximal [mm]")
            start = len(session.cad.stats.latencies_ms)
            for v in values:
                n = len(session.cad.stats.latencies_ms)
                field.fill(f"{round(v * 2) / 2:g}")
                field.press("Enter")
                end = time.monotonic() + 10
                while len(session.cad.stats.latencies_ms) == n and time.monotonic() < end:
                    time.sleep(0.002)
                time.sleep(0.05)
            lat = np.asarray(session.cad.stats.latencies_ms[start:])
    finally:
        studio.stop()
    base = []
    v5 = PRESETS["v5"]
    for v in values:
        d = dataclasses.replace(v5, proximal_length=round(v * 2) / 2)
        t0 = time.perf_counter()
        for p in build_parts(d).values():
            p.to_mesh()
        base.append((time.perf_counter() - t0) * 1e3)
    base_med = float(np.median(base))
    return {
        "median_ms": round(float(np.median(lat)), 2),
        "p90_ms": round(float(np.percentile(lat, 90)), 2),
        "changes": int(len(lat)),
        "cad_rebuild_median_ms": round(base_med, 2),
        "ratio_to_cad_rebuild": round(float(np.median(lat)) / base_med, 3),
    }
