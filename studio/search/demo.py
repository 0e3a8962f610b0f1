"""The demo run: a finished search shipped with the package, so a new studio has a gallery.

`pack_demo(run, out)` makes one from a run folder: its store (every design, score and event,
so the gallery, compare and progress tabs show the whole run) and the policy files of its
best `top` pool designs (by ranking score) and of its seeds, a few MB. The other designs keep
their rows and scores; their policy files are left out, so the studio shows them but offers
only those designs' policies to play.

`install_demo(runs_dir)` copies each shipped demo (`DEMO_DIR/<name>/`) into a runs folder
that holds no run yet, once: it leaves a mark (`.demo-installed`), so a demo the user deleted
does not come back. `studio serve` calls it (`--no-demo` skips it).
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import time
from importlib.resources import files
from pathlib import Path
from typing import Any

import pandas as pd

from studio.errors import SearchError

__all__ = ["DEMO_DIR", "DEMO_MARK", "install_demo", "pack_demo", "shipped_demos"]

DEMO_DIR = Path(str(files("studio").joinpath("demo")))
"""Shipped demo runs, one folder each (package data)."""
DEMO_MARK = ".demo-installed"
"""File a runs folder gets once the demos were copied into it."""
DEMO_FILE = "demo.json"
"""What a demo folder says about itself: its source run, when it was packed, its top designs."""


def shipped_demos(root: Path | None = None) -> list[Path]:
    """The demo run folders shipped (those with a store), by name."""
    root = DEMO_DIR if root is None else root
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if (p / "run.sqlite").is_file())


def pack_demo(run_dir: str | Path, out: str | Path, top: int = 5) -> dict[str, Any]:
    """Write the demo of run `run_dir` to folder `out` (replaced whole); returns demo.json."""
    from studio.atomic import copy_file_atomic, replace_folder, write_bytes_atomic
    from studio.search.lock import is_running
    from studio.search.store import STORE_FILE, RunStore, policy_problem

    run, out = Path(run_dir), Path(out)
    if top < 1:
        raise SearchError(f"top = {top}; a demo ships the policies of at least 1 design")
    if is_running(run):
        raise SearchError(f"run {str(run)!r} is running; stop it (or let it finish) before "
                          f"packing it as a demo")
    with RunStore.open(run, readonly=True) as store:
        best = store.top(top, pool_only=True)
        designs = store.designs()
        summary = store.summary()
    seeds = designs[(designs.kind == "seed") & ~designs.id.isin(best.id)]
    if best.empty:
        raise SearchError(f"run {str(run)!r} has no scored pool design to show")
    for _, r in pd.concat([best, seeds]).iterrows():
        problem = policy_problem(run / r["policy"], r["policy_sha256"], r["policy"])
        if problem is not None:
            raise SearchError(f"design #{r['id']}: {problem}")
    doc = {"source": run.name, "packed_at": time.time(), "status": summary["status"],
           "metric_version": summary["metric_version"],
           "designs": summary["designs_evaluated"],
           "top": [{"id": int(r["id"]), "name": str(r["name"]), "policy": str(r["policy"])}
                   for _, r in best.iterrows()],
           "seeds": [{"id": int(r["id"]), "name": str(r["name"]), "policy": str(r["policy"])}
                     for _, r in seeds.iterrows()]}
    with replace_folder(out, lambda e: e.name in _DEMO_NAMES) as tmp:
        src = sqlite3.connect(f"file:{run / STORE_FILE}?mode=ro", uri=True)
        dst = sqlite3.connect(tmp / STORE_FILE)
        try:
            src.backup(dst)
            # The log names no machine's paths: a seed copied from the shipped experts (a
            # run made before its log said so) by the experts' place in the package.
            from studio.policies.experts import POLICY_DIR

            for prefix in {str(POLICY_DIR.resolve()), str(POLICY_DIR)}:
                dst.execute("UPDATE events SET message = replace(message, ?, ?)",
                            (prefix, "studio/policies/experts"))
            dst.commit()
            dst.execute("PRAGMA journal_mode=DELETE")  # one file, no -wal beside it
            dst.execute("VACUUM")
            dst.commit()
        finally:
            src.close()
            dst.close()
        if (run / "config.json").is_file():
            copy_file_atomic(run / "config.json", tmp / "config.json")
        for item in [*doc["top"], *doc["seeds"]]:
            copy_file_atomic(run / item["policy"], tmp / item["policy"])
        write_bytes_atomic(tmp / DEMO_FILE, (json.dumps(doc, indent=2) + "\n").encode())
    return doc


_DEMO_NAMES = frozenset({"run.sqlite", "config.json", "policies", DEMO_FILE})


def install_demo(runs_dir: str | Path, root: Path | None = None) -> list[Path]:
    """Copy the shipped demos into `runs_dir` when it holds no run and never had them; the
    folders written (empty: nothing to do)."""
    from studio.atomic import replace_folder, write_bytes_atomic

    runs = Path(runs_dir)
    demos = shipped_demos(root)
    if not demos or (runs / DEMO_MARK).exists():
        return []
    if runs.is_dir() and any((p / "run.sqlite").exists() for p in runs.iterdir()):
        return []  # the user's own runs: leave the folder as it is
    written = []
    for demo in demos:
        target = runs / demo.name
        if target.exists():
            continue
        with replace_folder(target) as tmp:
            shutil.copytree(demo, tmp, dirs_exist_ok=True)
        written.append(target)
    write_bytes_atomic(runs / DEMO_MARK, json.dumps(
        {"installed": [p.name for p in written], "at": time.time()}).encode() + b"\n")
    return written
