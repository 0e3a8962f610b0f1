"""The run store's SQL schema, its version, and how a store of an older version is read.

Version 2 added the screened score's standard error (`auc_se`) and the confirmed score of a
design (`confirmed_*`: M re-scored at the reporting goal count, docs/search.md); version 3
the validated score (`validated_*`: M re-scored on held-out episodes once the run has chosen
its best, docs/search.md#validated-scores). An older store is migrated in place by a
writable opening (`migrate`: columns added, in one transaction); a read-only opening never
writes, and reads it through a temporary view that shows the new columns empty
(`read_as_current`).
"""

from __future__ import annotations

import json
import sqlite3
import time

__all__ = ["ADDED_IN_2", "ADDED_IN_3", "READABLE_VERSIONS", "SCHEMA", "SCHEMA_VERSION", "migrate",
           "read_as_current"]

SCHEMA_VERSION = 3
"""Version of the run store this studio writes."""
READABLE_VERSIONS = (1, 2, 3)
"""Versions this studio opens (older ones migrated or read as current)."""

ADDED_IN_2: tuple[tuple[str, str], ...] = (
    ("auc_se", "REAL"),
    ("confirmed_auc", "REAL"),
    ("confirmed_auc_se", "REAL"),
    ("confirmed_success_at_zero", "REAL"),
    ("confirmed_per_object", "TEXT"),
    ("confirmed_curve", "TEXT"),
    ("confirmed_per_goal", "TEXT"),
    ("confirmed_goals", "INTEGER"),
    ("confirmed_seed", "INTEGER"),
    ("confirmed_wall_s", "REAL"),
    ("confirmed_at", "REAL"),
)
"""Columns of `designs` added by version 2 (name, SQL type), in table order, all NULL-able:
the screened SE [%], and the confirmed M [%], its SE [%], S(0), per-object M, S(F) curve,
per-goal M [%] (for paired differences), goals, seed, wall time [s] and time."""

ADDED_IN_3: tuple[tuple[str, str], ...] = tuple(
    (name.replace("confirmed_", "validated_", 1), kind) for name, kind in ADDED_IN_2[1:])
"""Columns of `designs` added by version 3, the validated score: the confirmed score's
columns with `validated_` for `confirmed_` (the episodes' seed is the held-out one)."""

_ADDED = ADDED_IN_2 + ADDED_IN_3

SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS designs (
  id INTEGER PRIMARY KEY AUTOINCREMENT, key TEXT NOT NULL UNIQUE, kind TEXT NOT NULL,
  name TEXT, candidate_id INTEGER REFERENCES candidates(id), stone INTEGER NOT NULL,
  source_id INTEGER REFERENCES designs(id), parent_a INTEGER REFERENCES designs(id),
  parent_b INTEGER REFERENCES designs(id), lineage TEXT NOT NULL, vector TEXT NOT NULL,
  parameters TEXT NOT NULL, auc REAL, success_at_zero REAL, per_object TEXT, curve TEXT,
  env_steps INTEGER NOT NULL DEFAULT 0, wall_s REAL, fine_tuned INTEGER NOT NULL DEFAULT 0,
  distance_to_target REAL, policy TEXT NOT NULL, policy_sha256 TEXT NOT NULL,
  status TEXT NOT NULL, in_pool INTEGER NOT NULL, created_at REAL NOT NULL,
  {", ".join(f"{name} {kind}" for name, kind in _ADDED)});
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
"""The tables of a new store (version SCHEMA_VERSION)."""


def _missing(conn: sqlite3.Connection) -> list[tuple[str, str]]:
    have = {row[1] for row in conn.execute("PRAGMA main.table_info(designs)")}
    return [(name, kind) for name, kind in _ADDED if name not in have]


def migrate(conn: sqlite3.Connection, version: object) -> bool:
    """Bring a store of `version` to SCHEMA_VERSION in one transaction (columns added, the
    version and an event recorded); False when there was nothing to do. `conn` is in
    autocommit mode (isolation_level None)."""
    if version == SCHEMA_VERSION:
        return False
    conn.execute("BEGIN IMMEDIATE")
    try:
        for name, kind in _missing(conn):
            conn.execute(f"ALTER TABLE designs ADD COLUMN {name} {kind}")
        conn.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'",
                     (json.dumps(SCHEMA_VERSION),))
        conn.execute("INSERT INTO events(key, time, kind, message) VALUES (?, ?, 'store', ?) "
                     "ON CONFLICT(key) DO NOTHING",
                     (f"migrated:{SCHEMA_VERSION}", time.time(), f"run store migrated from "
                      f"schema version {version} to {SCHEMA_VERSION} (confirmed and validated "
                      f"scores)"))
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")
    return True


def read_as_current(conn: sqlite3.Connection) -> None:
    """Let a connection read an older store as if it were current, writing nothing to it: a
    TEMP view `designs` (TEMP objects live in the connection's own temporary database, which
    a read-only connection may write) shows the missing columns as NULL and shadows the
    store's table for unqualified names."""
    missing = _missing(conn)
    if missing:
        extra = ", ".join(f"NULL AS {name}" for name, _ in missing)
        conn.execute(f"CREATE TEMP VIEW designs AS SELECT *, {extra} FROM main.designs")
