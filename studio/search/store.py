"""The run store: one SQLite file per search run (`DIR/run.sqlite`, WAL mode), read via pandas.

One process writes (the run's, holding `DIR/run.lock`); any number read while it runs (WAL).
Every insert is keyed, so a resumed run that commits a result again changes nothing:
designs by `seed:<i>` or `c<candidate>:s<stone>`, candidates by their number, events tied
to a result by a key of the same kind.

Tables (JSON in TEXT columns; vectors are normalized, `SEARCH_NAMES` order):

- `meta(key, value)`: schema_version, config, status, reason, rng_state, next_candidate,
  pid, host, created_at, updated_at.
- `candidates`: id (Algorithm 1's i), parent_a, parent_b, source_id (designs.id), vector,
  parameters, distance (normalized, to the source), stones_planned, status
  (running | done | abandoned | failed | infeasible: its fingers overlap, never run), error,
  created_at, finished_at.
- `designs`: id, key, kind (seed | stone), name, candidate_id, stone (1 = first step; the last
  stone of a finished chain is the candidate; 0 for seeds), source_id, parent_a, parent_b,
  lineage (ids whose policies this one descends from, root first), vector, parameters, auc
  [%], success_at_zero, per_object {object: M [%]}, curve [{force, success}], env_steps,
  wall_s [s], fine_tuned, distance_to_target, policy (file), policy_sha256, status
  (seed | passed | failed), in_pool, created_at; since schema version 2 (`schema.py`) the
  screened SE auc_se [%] and the confirmed score: confirmed_auc, confirmed_auc_se [%],
  confirmed_success_at_zero, confirmed_per_object, confirmed_curve, confirmed_per_goal
  ([goals] M of each goal index [%], for paired differences), confirmed_goals,
  confirmed_seed, confirmed_wall_s [s], confirmed_at; since version 3 the validated score,
  the same columns with `validated_` (re-scored on held-out episodes at the run's end).
- `events`: id, key (NULL or unique), time, kind, candidate_id, design_id, message, data.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pandas as pd

from studio.errors import SearchError
from studio.search.lock import is_running
from studio.search.schema import (
    READABLE_VERSIONS,
    SCHEMA,
    SCHEMA_VERSION,
    migrate,
    read_as_current,
)
from studio.search.snapshot import ENDED, SNAPSHOT_COLUMNS, RunSnapshot, build_snapshot
from studio.text import short

__all__ = ["SCHEMA_VERSION", "STATUSES", "STORE_FILE", "RunStore", "damaged_store_errors",
           "sha256_file"]

STORE_FILE = "run.sqlite"
STATUSES = ("running", "stopped", "finished", "failed")

_JSON = {"vector", "parameters", "lineage", "per_object", "curve", "data",
         "confirmed_per_object", "confirmed_curve", "confirmed_per_goal",
         "validated_per_object", "validated_curve", "validated_per_goal"}
_DESIGN_COLS = ("key", "kind", "name", "candidate_id", "stone", "source_id", "parent_a",
                "parent_b", "lineage", "vector", "parameters", "auc", "auc_se",
                "success_at_zero", "per_object", "curve", "env_steps", "wall_s", "fine_tuned",
                "distance_to_target", "policy", "policy_sha256", "status", "in_pool")
_CONFIRMED_COLS = {"auc": "confirmed_auc", "auc_se": "confirmed_auc_se",
                   "success_at_zero": "confirmed_success_at_zero",
                   "per_object": "confirmed_per_object", "curve": "confirmed_curve",
                   "per_goal": "confirmed_per_goal", "goals": "confirmed_goals",
                   "seed": "confirmed_seed", "wall_s": "confirmed_wall_s"}
"""A confirmation's fields (messages.Confirmed) -> their `designs` columns."""
_VALIDATED_COLS = {k: v.replace("confirmed_", "validated_", 1)
                   for k, v in _CONFIRMED_COLS.items()}
"""A validation's fields (messages.Confirmed, held out) -> their `designs` columns."""
_SCORE = "COALESCE(confirmed_auc, auc)"
"""The ranking score in SQL: confirmed M where there is one, else the screened M."""

_DEFAULTS = {"env_steps": 0, "fine_tuned": False, "lineage": []}


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file (policy files are checked against it before use)."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def policy_problem(path: str | os.PathLike[str], sha: str, name: str | None = None
                   ) -> str | None:
    """Why a policy file must not be loaded (missing, or not the file whose sha256 the run
    recorded), else None. The one check every reader of a run's policies makes."""
    label = f"policy file {short(name or str(path), 160)}"
    try:
        present = Path(path).is_file()
    except OSError:  # a name too long for the file system, and the like: not there
        present = False
    if not present:
        return f"{label} is missing"
    if sha256_file(path) != sha:
        return (f"{label} does not match the sha256 recorded when it was written (changed or "
                f"corrupted)")
    return None


def verify_policy_file(path: str | os.PathLike[str], sha: str, *, name: str | None = None,
                       hint: str = "") -> None:
    """Raise SearchError (`policy_problem`, then `hint`) unless the file may be loaded."""
    problem = policy_problem(path, sha, name)
    if problem is not None:
        tail = hint if problem.endswith("missing") else "it was not loaded"
        raise SearchError(f"{problem}; {tail}" if tail else problem)


@contextlib.contextmanager
def damaged_store_errors(run_dir: str | os.PathLike[str]) -> Iterator[None]:
    """Turn what a damaged store raises while it is read (SQLite's "database disk image is
    malformed", pandas' wrapping of it, a garbled JSON value) into one SearchError; a full
    disk under a write ("database or disk is full") too."""
    path = Path(run_dir) / STORE_FILE
    try:
        yield
    except (sqlite3.DatabaseError, pd.errors.DatabaseError, json.JSONDecodeError) as exc:
        cause = exc.__cause__ if isinstance(exc.__cause__, sqlite3.Error) else exc
        what = str(cause).splitlines()[0] if str(cause) else type(cause).__name__
        if isinstance(cause, sqlite3.OperationalError) and "full" in what:
            raise SearchError(f"run store {str(path)!r} cannot be written: no space left on "
                              f"the device; it keeps its last committed state") from None
        raise SearchError(f"run store {str(path)!r} is damaged and cannot be read ({what}); "
                          f"its run cannot be shown or continued") from None


class RunStore:
    """The SQLite store of one run folder; `create` a new run or `open` an existing one."""

    def __init__(self, run_dir: Path, conn: sqlite3.Connection) -> None:
        self.run_dir, self.path, self._conn = run_dir, run_dir / STORE_FILE, conn

    # ---- opening -----------------------------------------------------------------------
    @classmethod
    def create(cls, run_dir: str | os.PathLike[str], config: dict[str, Any]) -> RunStore:
        """A new store in `run_dir` (refused if the folder already holds a run)."""
        folder = Path(run_dir)
        if (folder / STORE_FILE).exists():
            raise SearchError(f"{str(folder)!r} already holds a run ({STORE_FILE}); continue "
                              f"it with --resume or choose another run folder")
        folder.mkdir(parents=True, exist_ok=True)
        store = cls(folder, _connect(folder / STORE_FILE))
        store._conn.execute("PRAGMA journal_mode=WAL")
        store._conn.executescript(SCHEMA)
        now = time.time()
        with store.transaction():
            store._set(schema_version=SCHEMA_VERSION, config=config, status="stopped",
                       reason="created, not started yet", next_candidate=1, rng_state=None,
                       created_at=now, updated_at=now)
        return store

    @classmethod
    def open(cls, run_dir: str | os.PathLike[str], *, readonly: bool = False) -> RunStore:
        """The store of an existing run folder.

        `readonly`: a read-only connection (the studio's, and any reader beside the run
        process; WAL lets it read while the run writes), usable from any one thread at a time.
        """
        folder = Path(run_dir)
        if not (folder / STORE_FILE).is_file():
            raise SearchError(f"{str(folder)!r} is not a run folder: {STORE_FILE} is missing "
                              f"(start a run with `studio search --run-dir DIR`)")
        try:
            conn = (_connect_readonly(folder / STORE_FILE) if readonly
                    else _connect(folder / STORE_FILE))
            store = cls(folder, conn)
            version = store.meta("schema_version")
        except sqlite3.DatabaseError as exc:
            raise SearchError(f"{str(folder / STORE_FILE)!r} is not a readable run store: "
                              f"{exc}") from None
        if version not in READABLE_VERSIONS:
            store.close()
            raise SearchError(f"{str(store.path)!r} has schema_version {version!r}; this "
                              f"studio reads {', '.join(map(str, READABLE_VERSIONS))}")
        if version != SCHEMA_VERSION:
            try:
                store._upgrade(version, readonly)
            except BaseException:
                store.close()
                raise
        return store

    def _upgrade(self, version: object, readonly: bool) -> None:
        """Migrate an older store in place, or (read-only, or a file this process may not
        write) read it as current without writing (`studio.search.schema`)."""
        if not readonly:
            try:
                migrate(self._conn, version)
                return
            except sqlite3.OperationalError as exc:
                if "readonly" not in str(exc):
                    raise
        read_as_current(self._conn)

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> RunStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """One atomic write: BEGIN IMMEDIATE ... COMMIT (ROLLBACK on error)."""
        self._conn.execute("BEGIN IMMEDIATE")
        try:
            yield self._conn
        except BaseException:
            self._conn.execute("ROLLBACK")
            raise
        self._conn.execute("COMMIT")

    # ---- meta --------------------------------------------------------------------------
    def meta(self, key: str, default: Any = None) -> Any:
        row = self._conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return default if row is None else json.loads(row[0])

    def event_data(self, key: str) -> Any:
        """The decoded data of the event logged under `key` (None: no such event, or none)."""
        row = self._conn.execute("SELECT data FROM events WHERE key = ?", (key,)).fetchone()
        return None if row is None or row[0] is None else json.loads(row[0])

    def _set(self, **values: Any) -> None:
        self._conn.executemany(
            "INSERT INTO meta(key, value) VALUES (?, ?) "
            "ON CONFLICT(key) DO UPDATE SET value = excluded.value",
            [(k, json.dumps(v)) for k, v in {**values, "updated_at": time.time()}.items()])

    def set_meta(self, **values: Any) -> None:
        """Set meta values (JSON) in one transaction."""
        with self.transaction():
            self._set(**values)

    def set_status(self, status: str, reason: str | None = None, **meta: Any) -> None:
        if status not in STATUSES:
            raise SearchError(f"run status {status!r}; allowed: {', '.join(STATUSES)}")
        with self.transaction():
            self._set(status=status, reason=reason, **meta)
            word = "started" if status == "running" else status
            self._event("status", f"run {word}" + (f": {reason}" if reason else ""))

    # ---- writes (keyed, idempotent) ----------------------------------------------------
    def add_design(self, row: dict[str, Any], event: str | None = None,
                   event_data: Any = None,
                   confirmed: dict[str, Any] | None = None) -> tuple[int, bool]:
        """Insert a design row unless its key exists; returns (id, whether inserted).
        `event` (with `event_data`, JSON) is logged with it; `confirmed` (as for
        `set_confirmed`: a raced survivor's score) is its confirmed score, in the same
        transaction, so no kill leaves it pooled but unconfirmed."""
        with self.transaction() as c:
            cur = c.execute(
                f"INSERT INTO designs({', '.join(_DESIGN_COLS)}, created_at) VALUES "
                f"({', '.join('?' * len(_DESIGN_COLS))}, ?) ON CONFLICT(key) DO NOTHING",
                [_enc(k, row.get(k, _DEFAULTS.get(k))) for k in _DESIGN_COLS] + [time.time()])
            inserted = cur.rowcount == 1
            rid = int(c.execute("SELECT id FROM designs WHERE key = ?",
                                (row["key"],)).fetchone()[0])
            if inserted and event is not None:
                self._event("design", event, key=f"design:{row['key']}", design_id=rid,
                            candidate_id=row.get("candidate_id"), data=event_data)
            if confirmed is not None:
                self._rescored_in(c, "confirmed", rid, confirmed)
        return rid, inserted

    def set_scores(self, design_id: int, scores: dict[str, Any]) -> None:
        """Fill a seed's scores once (a second call changes nothing)."""
        cols = ("auc", "auc_se", "success_at_zero", "per_object", "curve", "wall_s")
        with self.transaction() as c:
            cur = c.execute(f"UPDATE designs SET {', '.join(f'{k} = ?' for k in cols)} "
                            f"WHERE id = ? AND auc IS NULL",
                            [_enc(k, scores.get(k)) for k in cols] + [design_id])
            if cur.rowcount:
                self._event("seed", f"design #{design_id} scored M {scores['auc']:.2f} %",
                            key=f"scores:{design_id}", design_id=design_id)

    def set_confirmed(self, design_id: int, scores: dict[str, Any]) -> None:
        """Record a design's confirmed score once (a second call changes nothing).

        Args:
          scores: `messages.Confirmed` fields: auc, auc_se [%], success_at_zero, per_object,
            curve, per_goal [goals] (M of each goal index [%]), goals, seed, wall_s [s].
        """
        self._set_rescored("confirmed", design_id, scores)

    def set_validated(self, design_id: int, scores: dict[str, Any]) -> None:
        """Record a design's validated score (held-out episodes) once; `scores` as for
        `set_confirmed`."""
        self._set_rescored("validated", design_id, scores)

    def _set_rescored(self, stage: str, design_id: int, scores: dict[str, Any]) -> None:
        with self.transaction() as c:
            self._rescored_in(c, stage, design_id, scores)

    def _rescored_in(self, c: sqlite3.Connection, stage: str, design_id: int,
                     scores: dict[str, Any]) -> None:
        """`_set_rescored` inside the caller's transaction."""
        columns = _CONFIRMED_COLS if stage == "confirmed" else _VALIDATED_COLS
        cols = list(columns.values())
        cur = c.execute(
            f"UPDATE designs SET {', '.join(f'{k} = ?' for k in cols)}, {stage}_at = ? "
            f"WHERE id = ? AND {stage}_auc IS NULL",
            [_enc(col, scores.get(k)) for k, col in columns.items()]
            + [time.time(), design_id])
        if cur.rowcount:
            row = c.execute("SELECT auc, confirmed_auc FROM designs WHERE id = ?",
                            (design_id,)).fetchone()
            before = None if row is None else (row[0] if stage == "confirmed" else row[1])
            label = "screened" if stage == "confirmed" else "confirmed"
            known = "" if before is None else f" ({label} {before:.2f} %)"
            where = (f"{scores['goals']} goals" if stage == "confirmed"
                     else f"{scores['goals']} goals, held-out seed {scores['seed']}")
            self._event("confirm" if stage == "confirmed" else "validate",
                        f"design #{design_id} {stage}: M "
                        f"{_pm(scores['auc'], scores.get('auc_se'))} at {where}{known}",
                        key=f"{stage}:{design_id}", design_id=design_id)

    def add_candidate(self, row: dict[str, Any], rng_state: dict[str, Any],
                      event_data: Any = None) -> None:
        """Record candidate `row["id"]` with the generator state after sampling it;
        `event_data` (JSON) goes with its event (the chain's threshold `q`)."""
        cols = ("id", "parent_a", "parent_b", "source_id", "vector", "parameters", "distance",
                "stones_planned", "status")
        with self.transaction() as c:
            c.execute(f"INSERT INTO candidates({', '.join(cols)}, created_at) VALUES "
                      f"({', '.join('?' * len(cols))}, ?) ON CONFLICT(id) DO NOTHING",
                      [_enc(k, row.get(k)) for k in cols] + [time.time()])
            self._set(rng_state=rng_state, next_candidate=int(row["id"]) + 1)
            self._event("candidate", f"candidate {row['id']}: {row['stones_planned']} stones "
                        f"from design #{row['source_id']}", key=f"candidate:{row['id']}",
                        candidate_id=row["id"], data=event_data)

    def finish_candidate(self, candidate_id: int, status: str, error: str | None = None) -> None:
        with self.transaction() as c:
            cur = c.execute("UPDATE candidates SET status = ?, error = ?, finished_at = ? "
                            "WHERE id = ? AND status = 'running'",
                            (status, error, time.time(), candidate_id))
            if cur.rowcount:
                self._event("candidate", f"candidate {candidate_id} {status}"
                            + (f": {error}" if error else ""),
                            key=f"finished:{candidate_id}", candidate_id=candidate_id)

    def reopen_candidate(self, candidate_id: int, why: str) -> None:
        """Set a failed candidate running again (its chain goes on from its last stone)."""
        with self.transaction() as c:
            cur = c.execute("UPDATE candidates SET status = 'running', error = NULL, "
                            "finished_at = NULL WHERE id = ? AND status = 'failed'",
                            (candidate_id,))
            if cur.rowcount:
                self._event("candidate", f"candidate {candidate_id} reopened: {why}",
                            candidate_id=candidate_id)

    def add_event(self, kind: str, message: str, **fields: Any) -> None:
        with self.transaction():
            self._event(kind, message, **fields)

    def _event(self, kind: str, message: str, *, key: str | None = None,
               candidate_id: int | None = None, design_id: int | None = None,
               data: Any = None) -> None:
        self._conn.execute(
            "INSERT INTO events(key, time, kind, candidate_id, design_id, message, data) "
            "VALUES (?, ?, ?, ?, ?, ?, ?) ON CONFLICT(key) DO NOTHING",
            (key, time.time(), kind, candidate_id, design_id, message,
             None if data is None else json.dumps(data)))

    # ---- reads -------------------------------------------------------------------------
    def _frame(self, sql: str, params: tuple[Any, ...] = ()) -> pd.DataFrame:
        df = pd.read_sql_query(sql, self._conn, params=params)
        for col in _JSON & set(df.columns):
            df[col] = [json.loads(v) if isinstance(v, str) else None for v in df[col]]
        if "confirmed_auc" in df.columns:  # the ranking score beside the stored ones
            confirmed = df["confirmed_auc"].notna()
            df["score"] = df["confirmed_auc"].where(confirmed, df["auc"]).astype(float)
            df["score_se"] = df["confirmed_auc_se"].where(confirmed, df["auc_se"]).astype(float)
            df["confirmed"] = confirmed
        if "validated_auc" in df.columns:
            df["validated"] = df["validated_auc"].notna()
        return df

    def designs(self) -> pd.DataFrame:
        """Every design evaluated or seeded, by id; beside the stored columns, `score` (the
        confirmed M where there is one, else the screened M [%]), `score_se` and
        `confirmed` (bool), as in `pool`, `stones` and `top`."""
        return self._frame("SELECT * FROM designs ORDER BY id")

    def pool(self) -> pd.DataFrame:
        """The elite pool D_e: seeds and every stone that scored above q, by id."""
        return self._frame("SELECT * FROM designs WHERE in_pool = 1 ORDER BY id")

    def candidates(self) -> pd.DataFrame:
        return self._frame("SELECT * FROM candidates ORDER BY id")

    def events(self) -> pd.DataFrame:
        return self._frame("SELECT * FROM events ORDER BY id")

    def stones(self, candidate_id: int) -> pd.DataFrame:
        """The recorded stones of one candidate's chain, in order."""
        return self._frame("SELECT * FROM designs WHERE candidate_id = ? ORDER BY stone",
                           (candidate_id,))

    def top(self, k: int = 10, pool_only: bool = False) -> pd.DataFrame:
        """The `k` best scored designs by ranking score (confirmed M where there is one,
        else the screened M), best first (ties: the earlier)."""
        where = "auc IS NOT NULL" + (" AND in_pool = 1" if pool_only else "")
        return self._frame(f"SELECT * FROM designs WHERE {where} ORDER BY {_SCORE} DESC, id "
                           f"LIMIT ?", (int(k),))

    def design(self, design_id: int) -> pd.Series:
        """One design's row (the columns of `designs`)."""
        df = self._frame("SELECT * FROM designs WHERE id = ?", (int(design_id),))
        if df.empty:
            raise SearchError(f"run {str(self.run_dir)!r} has no design #{design_id}")
        return df.iloc[0]

    def signature(self) -> tuple[Any, ...]:
        """Changes whenever the run commits anything or its process starts or ends: every
        write adds an event or a design row or updates `meta.updated_at` (a few indexed
        aggregates, cheap to poll)."""
        row = self._conn.execute(
            "SELECT (SELECT MAX(id) FROM events), (SELECT MAX(id) FROM designs), "
            "(SELECT COUNT(*) FROM designs), (SELECT value FROM meta WHERE key = 'updated_at')"
        ).fetchone()
        return (*row, is_running(self.run_dir))

    def snapshot(self, name: str | None = None) -> RunSnapshot:
        """What the studio shows of the run, read in one transaction (a consistent view while
        the run writes); JSON is decoded only for the elite pool."""
        conn = self._conn
        conn.execute("BEGIN")
        try:
            meta = {k: json.loads(v) for k, v in conn.execute("SELECT key, value FROM meta")}
            rows = conn.execute(f"SELECT {', '.join(SNAPSHOT_COLUMNS)} FROM designs "
                                f"ORDER BY id").fetchall()
            by_status = dict(conn.execute(
                "SELECT status, COUNT(*) FROM candidates GROUP BY status").fetchall())
            events = tuple(r[0] for r in conn.execute(
                "SELECT message FROM events ORDER BY id DESC LIMIT 5"))
        finally:
            conn.execute("COMMIT")
        return build_snapshot(self.run_dir, name, meta, rows, by_status, events)

    def curve(self, design_id: int) -> list[dict[str, float]]:
        """The S(F) curve of one design ([{force, success}], empty when unscored)."""
        row = self._conn.execute("SELECT curve FROM designs WHERE id = ?",
                                 (int(design_id),)).fetchone()
        if row is None:
            raise SearchError(f"run {str(self.run_dir)!r} has no design #{design_id}")
        return json.loads(row[0]) if row[0] else []

    def summary(self) -> dict[str, Any]:
        """Status, counts and the best design (the document `studio runs show --json`)."""
        status, reason = self.meta("status"), self.meta("reason")
        if status == "running" and not is_running(self.run_dir):
            status, reason = "failed", ("the run process ended without closing the run "
                                        "(killed or crashed); `studio search --resume` "
                                        "continues it")
        count = self._conn.execute
        evaluated = count("SELECT COUNT(*) FROM designs WHERE auc IS NOT NULL").fetchone()[0]
        pool = count("SELECT COUNT(*) FROM designs WHERE in_pool = 1").fetchone()[0]
        by_status = dict(count("SELECT status, COUNT(*) FROM candidates GROUP BY status")
                         .fetchall())
        config = self.meta("config") or {}
        best = self.top(1)
        confirmed = count("SELECT COUNT(*) FROM designs WHERE confirmed_auc IS NOT NULL"
                          ).fetchone()[0]
        validated = count("SELECT COUNT(*) FROM designs WHERE validated_auc IS NOT NULL"
                          ).fetchone()[0]
        seeds = self._frame("SELECT id, name, auc, auc_se, confirmed_auc, confirmed_auc_se, "
                            "validated_auc, validated_auc_se FROM designs WHERE kind = 'seed' "
                            "ORDER BY id")
        return {
            "run_dir": str(self.run_dir), "status": status, "reason": reason,
            "designs_evaluated": int(evaluated), "pool_size": int(pool),
            "designs_confirmed": int(confirmed), "designs_validated": int(validated),
            "candidates": {"total": config.get("N"), "sampled": sum(by_status.values()),
                           **{k: int(by_status.get(k, 0))
                              for k in ("running", *ENDED)}},
            "best": None if best.empty else _brief(best.iloc[0]),
            "seeds": [{"id": int(r["id"]), "name": r["name"], "auc": _opt_float(r["auc"]),
                       **_score(r)} for _, r in seeds.iterrows()],
            "created_at": self.meta("created_at"), "updated_at": self.meta("updated_at"),
            "active_s": self.meta("active_s"), "config": config,
            "metric_version": self.meta("metric_version"),
        }

    def working_time(self, t: float | None = None) -> float:
        """The run's working time [s] at wall-clock time `t` (None: its last record, meta
        `active_s`): the time its run processes had worked by then, pauses between them left
        out. Each process records when it began and the working time then (meta
        `sessions`); for a run from before they were recorded, the spans of its processes
        from their events."""
        sessions = self.meta("sessions")
        if t is None:
            active = self.meta("active_s")
            if active is not None:
                return float(active)
        if t is not None and sessions:
            began = [(float(a), float(b)) for a, b in sessions if a <= t]
            if began:
                start, before = began[-1]
                return before + t - start
        # recorded before working time was: from its events, each process's span from its
        # "run started" to its last event before the next one
        end = math.inf if t is None else t
        return sum(max(0.0, min(b, end) - a) for a, b in self._spans())

    def _spans(self) -> list[tuple[float, float]]:
        """Wall-clock spans of the run's processes, from the events."""
        rows = self._conn.execute("SELECT time, kind = 'status' AND message LIKE 'run started%' "
                                  "FROM events ORDER BY id").fetchall()
        spans: list[tuple[float, float]] = []
        start: float | None = None
        last = 0.0
        for when, started in rows:
            if started:
                if start is not None:
                    spans.append((start, last))
                start = float(when)
            last = float(when)
        if start is not None:
            spans.append((start, max(last, float(self.meta("updated_at", last)))))
        return spans

    def integrity_check(self, check_files: bool = True) -> list[str]:
        """Problems found (empty: the store is sound): SQLite's own check, references,
        duplicate or missing stones, and (check_files) pool policy files against their hash."""
        c = self._conn
        problems = [r[0] for r in c.execute("PRAGMA integrity_check").fetchall()
                    if r[0] != "ok"]
        problems += [f"{r[0]} row {r[1]} refers to a missing {r[2]} row"
                     for r in c.execute("PRAGMA foreign_key_check").fetchall()]
        for cid, stone, n in c.execute(
                "SELECT candidate_id, stone, COUNT(*) FROM designs WHERE kind = 'stone' "
                "GROUP BY candidate_id, stone HAVING COUNT(*) > 1"):
            problems.append(f"candidate {cid} stone {stone} is recorded {n} times")
        for cid, n, top in c.execute(
                "SELECT candidate_id, COUNT(*), MAX(stone) FROM designs WHERE kind = 'stone' "
                "GROUP BY candidate_id"):
            if n != top:
                problems.append(f"candidate {cid} has {n} stones recorded but the last is {top}")
        if check_files:
            for rid, policy, sha in c.execute(
                    "SELECT id, policy, policy_sha256 FROM designs WHERE in_pool = 1"):
                problem = policy_problem(self.run_dir / policy, sha, f"{policy}")
                if problem is not None:
                    problems.append(problem.replace(f"{policy!r}", f"{policy!r} of design #{rid}",
                                                    1))
        return problems


def _brief(row: pd.Series) -> dict[str, Any]:
    return {"id": int(row["id"]), "name": str(row["name"]), "auc": float(row["auc"]),
            **_score(row),
            "parameters": row["parameters"], "in_pool": bool(row["in_pool"]),
            "candidate_id": _opt_int(row["candidate_id"]), "stone": int(row["stone"])}


def _score(row: pd.Series) -> dict[str, Any]:
    """The ranking score of a row read by `_frame`: score [%], score_se [%] (None where
    unknown), confirmed."""
    return {"score": _opt_float(row["score"]), "score_se": _opt_float(row["score_se"]),
            "confirmed": bool(row["confirmed"]),
            "validated_auc": _opt_float(row.get("validated_auc")),
            "validated_auc_se": _opt_float(row.get("validated_auc_se"))}


def _pm(m: float, se: float | None) -> str:
    """`M +- SE %` text (no SE where it is unknown)."""
    return f"{m:.2f} %" if se is None else f"{m:.2f} +- {se:.2f} %"


def _opt_int(v: Any) -> int | None:
    return None if v is None or pd.isna(v) else int(v)


def _opt_float(v: Any) -> float | None:
    return None if v is None or pd.isna(v) else float(v)


def _enc(key: str, value: Any) -> Any:
    if key in _JSON:
        return None if value is None else json.dumps(value)
    if isinstance(value, bool):
        return int(value)
    return value


def _connect_readonly(path: Path) -> sqlite3.Connection:
    return sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=5.0,
                           isolation_level=None, check_same_thread=False)


def _connect(path: Path) -> sqlite3.Connection:
    conn = sqlite3.connect(path, timeout=30.0, isolation_level=None)
    conn.execute("PRAGMA synchronous=FULL")
    conn.execute("PRAGMA foreign_keys=ON")
    return conn
