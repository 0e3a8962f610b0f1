"""Helpers of the fault tests: a small disk (tmpfs), damaged SQLite pages, tiny run folders,
and the check that nothing half-written is visible."""

from __future__ import annotations

import contextlib
import os
import random
import sqlite3
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from studio.design import PRESETS


@contextlib.contextmanager
def small_disk(folder: Path, size: str = "256k") -> Iterator[Path]:
    """A tmpfs of `size` mounted on `folder` (skips the test where mounting is not allowed)."""
    folder.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({r.stderr.strip() or r.returncode}); "
                    f"the in-process ENOSPC tests cover the same code")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True, check=False)


def fill(folder: Path) -> None:
    """Fill the file system of `folder` (a file `filler` takes every free byte)."""
    fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        while True:
            os.write(fd, b"\0" * 4096)
    except OSError:
        pass
    finally:
        os.close(fd)


def corrupt_pages(db: Path, table: str, seed: int = 0) -> list[int]:
    """Overwrite the root page and the page after it of `table` with random bytes, the
    file header (page 1) untouched; returns the page numbers overwritten."""
    conn = sqlite3.connect(db)
    page_size = conn.execute("PRAGMA page_size").fetchone()[0]
    root = conn.execute("SELECT rootpage FROM sqlite_master WHERE name = ?",
                        (table,)).fetchone()[0]
    n_pages = conn.execute("PRAGMA page_count").fetchone()[0]
    conn.close()
    pages = [p for p in (root, root + 1) if 1 < p <= n_pages]
    rng = random.Random(seed)
    with open(db, "r+b") as fh:
        for p in pages:
            fh.seek((p - 1) * page_size)
            fh.write(bytes(rng.randrange(256) for _ in range(page_size)))
    return pages


def integrity_ok(db: Path) -> bool:
    conn = sqlite3.connect(db)
    try:
        return conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    finally:
        conn.close()


def hidden_tmp(folder: Path) -> list[Path]:
    """Temporaries of atomic writes anywhere under `folder`."""
    return [p for p in folder.rglob(".*.tmp")]


def seed_policies(folder: Path) -> dict[str, str]:
    """Untrained ppo policies for v3 and v5 in the `studio train` format (for runs
    that never need a policy that learned anything; tests/test_search_run.py uses it too)."""
    from studio.policies.checkpoint import save_ppo_policy
    from studio.policies.networks import ActorCritic
    from studio.task.env import Task

    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for name in ("v3", "v5"):
        layout = Task.for_design(PRESETS[name]).layout
        model = ActorCritic(layout.obs_dim, layout.act_dim)
        out[name] = str(save_ppo_policy(folder / f"{name}.pt", model, layout.to_json(),
                                        design=PRESETS[name].to_json()))
    return out


def tiny_config(policies: dict[str, str], **changes: object):  # type: ignore[no-untyped-def]
    from studio.search import PoolEntry, SearchConfig

    pool = (PoolEntry("v3", policies["v3"]), PoolEntry("v5", policies["v5"]))
    return SearchConfig.for_budget("tiny", **{"initial_pool": pool, "executor": "inline",
                                              **changes})


def filled_store(run_dir: Path, designs: int = 60) -> Path:
    """A run store with many rows (several pages per table), written directly."""
    from studio.search.store import RunStore

    store = RunStore.create(run_dir, {"N": 6})
    v = PRESETS["v5"]
    for i in range(designs):
        store.add_design({"key": f"seed:{i}", "kind": "seed", "name": f"d{i}", "stone": 0,
                          "vector": v.normalized().tolist(), "parameters": v.parameters(),
                          "policy": f"policies/p{i}.pt", "policy_sha256": "0" * 64,
                          "status": "seed", "in_pool": True, "auc": float(i),
                          "per_object": {"sphere": float(i)}, "curve": []},
                         event=f"seed d{i} " + "x" * 200)
    store.set_status("finished")
    store.close()
    return run_dir / "run.sqlite"


# The run store as schema version 1 wrote it (before confirmed scores), verbatim.
V1_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS designs (
  id INTEGER PRIMARY KEY AUTOINCREMENT, key TEXT NOT NULL UNIQUE, kind TEXT NOT NULL,
  name TEXT, candidate_id INTEGER REFERENCES candidates(id), stone INTEGER NOT NULL,
  source_id INTEGER REFERENCES designs(id), parent_a INTEGER REFERENCES designs(id),
  parent_b INTEGER REFERENCES designs(id), lineage TEXT NOT NULL, vector TEXT NOT NULL,
  parameters TEXT NOT NULL, auc REAL, success_at_zero REAL, per_object TEXT, curve TEXT,
  env_steps INTEGER NOT NULL DEFAULT 0, wall_s REAL, fine_tuned INTEGER NOT NULL DEFAULT 0,
  distance_to_target REAL, policy TEXT NOT NULL, policy_sha256 TEXT NOT NULL,
  status TEXT NOT NULL, in_pool INTEGER NOT NULL, created_at REAL NOT NULL);
CREATE TABLE IF NOT EXISTS candidates (
  id INTEGER PRIMARY KEY, parent_a INTEGER REFERENCES designs(id),
  parent_b INTEGER REFERENCES designs(id), source_id INTEGER REFERENCES designs(id),
  vector TEXT NOT NULL, parameters TEXT NOT NULL, distance REAL NOT NULL,
  stones_planned INTEGER NOT NULL, status TEXT NOT NULL, error TEXT,
  created_at REAL NOT NULL, finished_at REAL);
CREATE TABLE IF NOT EXISTS events (
  id INTEGER PRIMARY KEY AUTOINCREMENT, key TEXT UNIQUE, time REAL NOT NULL,
  kind TEXT NOT NULL, candidate_id INTEGER, design_id INTEGER, message TEXT NOT NULL,
  data TEXT);
CREATE INDEX IF NOT EXISTS designs_by_candidate ON designs(candidate_id, stone);
"""


def as_version_1(run_dir: Path) -> Path:
    """Rewrite the (closed) run store of `run_dir` as schema version 1 wrote it: the v1
    tables holding the rows' v1 columns, schema_version 1. Returns the store's path."""
    db = run_dir / "run.sqlite"
    conn = sqlite3.connect(db)
    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    conn.close()
    current = db.with_name("current.sqlite")
    db.rename(current)
    for tail in ("-wal", "-shm"):
        db.with_name(db.name + tail).unlink(missing_ok=True)
    conn = sqlite3.connect(db, isolation_level=None)
    conn.execute("PRAGMA journal_mode=WAL")
    conn.executescript(V1_SCHEMA)
    conn.execute("ATTACH DATABASE ? AS cur", (str(current),))
    conn.execute("BEGIN")
    for table in ("meta", "candidates", "designs", "events"):
        cols = ", ".join(r[1] for r in conn.execute(f"PRAGMA main.table_info({table})"))
        conn.execute(f"INSERT INTO main.{table}({cols}) SELECT {cols} FROM cur.{table}")
    conn.execute("UPDATE main.meta SET value = '1' WHERE key = 'schema_version'")
    conn.execute("COMMIT")
    conn.execute("DETACH DATABASE cur")
    conn.close()
    current.unlink()
    return db
