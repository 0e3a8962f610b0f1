"""Gallery benchmark: a run store of 500 designs shown in a real browser; a new best design
is committed and timed until its card reads #1 in the page.

The store is synthetic (made-up scores on random designs of the box, the schema of a real
run): what is timed is the studio's side, the poll of the store, the snapshot read, the
card updates and their way to the browser, not a search. Figures: commit -> the browser
shows the new #1 (median, p90, max), the snapshot read of the whole store, the server's work
per commit (the poll that saw it, the tab's gallery, compare and plot updates included), and
the poll period that bounds the first.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from studio.design import PRESETS, HandDesign
from studio.task.auc import passes_q

__all__ = ["add_arguments", "add_synthetic_design", "run", "synthetic_run"]

_OBJECTS = ("barbell", "board", "cross3d", "pen", "ring", "sphere")
_FORCES = np.linspace(0.0, 1.0, 11)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--designs", type=int, default=500, help="designs in the store")
    parser.add_argument("--updates", type=int, default=12, help="new best designs to time")


def add_synthetic_design(store: Any, i: int, auc: float, rng: np.random.Generator,
                         q: float = 20.0) -> int:
    """Commit stone `i` (a random design with made-up scores M = `auc`) to `store`; its id."""
    design = HandDesign.from_normalized(rng.random(19), fingertip="rounded", name=f"c{i}s1")
    s0 = min(1.0, auc / 75.0)  # S(F) = s0 (1 - F / 2): its AUC is 0.75 s0
    per_object = {o: float(np.clip(auc + rng.normal(0, 8), 0, 100)) for o in _OBJECTS}
    rid, _ = store.add_design({
        "key": f"synthetic:{i}", "kind": "stone", "name": design.name, "candidate_id": None,
        "stone": 1 + i % 3, "source_id": 1 + i % 2, "lineage": [1 + i % 2],
        "vector": design.normalized().tolist(), "parameters": design.parameters(),
        "auc": float(auc), "success_at_zero": s0, "per_object": per_object,
        "curve": [{"force": float(f), "success": float(s0 * (1 - f / 2))} for f in _FORCES],
        "env_steps": int(rng.integers(0, 300_000)), "wall_s": 1.0, "fine_tuned": True,
        "distance_to_target": 0.0, "policy": f"policies/synthetic/{i}.pt",
        "policy_sha256": "0" * 64, "status": "passed" if passes_q(auc, q) else "failed",
        "in_pool": passes_q(auc, q)}, event=f"synthetic design {i}: M {auc:.2f} %")
    return rid


def synthetic_run(run_dir: str | Path, n: int = 500, seed: int = 0) -> Path:
    """A finished run store of `n` designs: the v3 and v5 seeds and n - 2 synthetic stones
    with M uniform in [0, 60] % (those above q = 20 % in the pool)."""
    from studio.search.config import PoolEntry, SearchConfig
    from studio.search.store import RunStore

    rng = np.random.default_rng(seed)
    config = SearchConfig.for_budget("tiny", N=n, initial_pool=(
        PoolEntry("v3", "v3.pt"), PoolEntry("v5", "v5.pt")))
    folder = Path(run_dir)
    from studio.search.pool import current_metric_version

    with RunStore.create(folder, config.to_json()) as store:
        store.set_meta(metric_version=current_metric_version())
        for k, name in enumerate(("v3", "v5")):
            d = PRESETS[name]
            rid, _ = store.add_design({
                "key": f"seed:{k}", "kind": "seed", "name": name, "stone": 0, "lineage": [],
                "vector": d.normalized().tolist(), "parameters": d.parameters(),
                "policy": f"policies/seeds/{k:02d}_{name}.pt", "policy_sha256": "0" * 64,
                "status": "seed", "in_pool": True})
            store.set_scores(rid, {"auc": 25.0 + k, "success_at_zero": 0.4, "wall_s": 1.0,
                                   "per_object": {o: 25.0 for o in _OBJECTS},
                                   "curve": [{"force": float(f), "success": 0.4 * (1 - f / 2)}
                                             for f in _FORCES]})
        for i in range(n - 2):
            add_synthetic_design(store, i, float(rng.uniform(0, 60)), rng)
        store.set_status("finished")
    return folder


def run(args: argparse.Namespace) -> dict:
    from studio.search.store import RunStore
    from studio.ui.app import Studio
    from studio.ui.browser import headless_page

    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp)
        folder = synthetic_run(runs / "big", args.designs)
        reads = []
        with RunStore.open(folder, readonly=True) as reader:
            for _ in range(20):
                t0 = time.perf_counter()
                snap = reader.snapshot()
                reads.append((time.perf_counter() - t0) * 1e3)
        studio = Studio(port=0, physics=False, runs_dir=runs)
        rng = np.random.default_rng(1)
        latency = []
        try:
            with headless_page(f"http://127.0.0.1:{studio.port}") as page:
                page.get_by_text("Gallery", exact=True).click()
                page.get_by_text("rank 1 · M", exact=False).first.wait_for(timeout=30000)
                with RunStore.open(folder) as store:
                    for k in range(args.updates):
                        auc = 61.0 + k
                        t0 = time.perf_counter()
                        add_synthetic_design(store, 10_000 + k, auc, rng)
                        page.wait_for_function(
                            "t => document.body.innerText.includes(t)",
                            arg=f"rank 1 · M {auc:.1f} %", timeout=10000, polling=10)
                        latency.append((time.perf_counter() - t0) * 1e3)
                        time.sleep(0.2)
            refresh = studio.runs.refresh_ms[-args.updates:] if studio.runs else []
        finally:
            studio.stop()
    lat = np.asarray(latency)
    return {
        "designs": args.designs,
        "elites": snap.pool_size,
        "commit_to_browser_median_ms": round(float(np.median(lat)), 1),
        "commit_to_browser_p90_ms": round(float(np.percentile(lat, 90)), 1),
        "commit_to_browser_max_ms": round(float(lat.max()), 1),
        "snapshot_read_median_ms": round(float(np.median(reads)), 2),
        "server_poll_with_tab_updates_median_ms": round(float(np.median(refresh)), 2)
        if refresh else None,
        "poll_period_ms": round(1e3 * (studio.runs.period_s if studio.runs else 0.0), 1),
        "updates": int(len(lat)),
    }
