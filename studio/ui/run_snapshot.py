"""What the studio shows of a search run: a read-only snapshot of its store (`run.sqlite`).

The studio only reads a run's store, through a read-only SQLite connection (WAL lets it
read while the run process writes). `store_signature` is the cheap poll (a few indexed
aggregates): it changes with every committed write, because every write of the store adds
an event row or a design row, or updates `meta.updated_at`. `read_snapshot` then reads the
rows the gallery and the plots need, decoding JSON only for the elite pool.
"""

from __future__ import annotations

import bisect
import json
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from studio.design import HandDesign
from studio.errors import SearchError
from studio.search.lock import is_running
from studio.search.store import SCHEMA_VERSION, STORE_FILE

__all__ = ["Elite", "Progress", "RunSnapshot", "connect_readonly", "read_curve",
           "read_snapshot", "store_signature"]

_SIGNATURE_SQL = ("SELECT (SELECT MAX(id) FROM events), (SELECT MAX(id) FROM designs), "
                  "(SELECT COUNT(*) FROM designs), "
                  "(SELECT value FROM meta WHERE key = 'updated_at')")
_DESIGN_SQL = ("SELECT id, key, kind, name, candidate_id, stone, source_id, lineage, auc, "
               "success_at_zero, per_object, env_steps, fine_tuned, in_pool, parameters, "
               "policy FROM designs ORDER BY id")


@dataclass(frozen=True)
class Elite:
    """One design of a run's elite pool (an `in_pool` row of `designs`)."""

    id: int
    """Row id in the run's `designs` table."""
    name: str
    """Stored name: the preset of a seed, `c<candidate>s<stone>` of a stone."""
    kind: str
    """`seed` or `stone`."""
    candidate_id: int | None
    """The candidate whose chain produced it (None for seeds)."""
    stone: int
    """Stepping stones from its source design (0 for seeds)."""
    source_id: int | None
    """The pool design its chain started from (None for seeds)."""
    lineage: tuple[int, ...]
    """Designs whose policies it descends from, root first."""
    auc: float | None
    """M [%]; None for a seed not scored yet."""
    success_at_zero: float | None
    """S(0), success rate without external force."""
    per_object: dict[str, float]
    """M per object [%]."""
    parameters: dict[str, Any]
    """Every design parameter by name (`HandDesign.parameters()`)."""
    policy: str
    """Its expert policy file, relative to the run folder."""
    env_steps: int
    """Environment steps spent fine-tuning it."""
    fine_tuned: bool
    """Whether its policy was fine-tuned (False: it passed q with its source's policy)."""

    def design(self, run: str = "") -> HandDesign:
        """The design, named after the run and the row (`RUN-d<id>-<name>`)."""
        label = f"{run}-d{self.id}-{self.name}" if run else f"d{self.id}-{self.name}"
        return HandDesign.from_parameters(self.parameters, name=label[:64])

    @property
    def label(self) -> str:
        """Short text naming it in menus: `#id name (M %)`."""
        m = "unscored" if self.auc is None else f"M {self.auc:.1f} %"
        return f"#{self.id} {self.name} ({m})"


@dataclass(frozen=True)
class Progress:
    """The run's history, one entry per scored design in commit (id) order."""

    evaluated: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Designs evaluated so far, 1..n (n,)."""
    best: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Best M of every design scored so far [%] (n,)."""
    median: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Median M of the scored elite pool so far [%] (n,)."""
    pool: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Pool size so far (n,)."""
    env_steps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Environment steps spent so far (fine-tuning) (n,)."""


@dataclass(frozen=True)
class RunSnapshot:
    """A run as the studio shows it."""

    name: str
    """The run folder's name (its key in the runs folder)."""
    run_dir: Path
    """The run folder."""
    status: str
    """running | stopped | finished | failed (a run whose process died reads as failed),
    or `unreadable` when the store cannot be read (`reason` says why)."""
    reason: str | None = None
    """Why it is stopped or failed."""
    N: int | None = None
    """Candidates the run samples in all."""
    candidates_done: int = 0
    """Candidates whose chain ended (done, abandoned or failed)."""
    candidates_running: int = 0
    """Candidates whose chain is under way."""
    designs_evaluated: int = 0
    """Designs with a score, seeds included."""
    pool_size: int = 0
    """Designs in the elite pool."""
    best_auc: float | None = None
    """Best M so far [%]."""
    env_steps: int = 0
    """Environment steps spent fine-tuning, all designs."""
    updated_at: float | None = None
    """Last write of the run's meta [s since the epoch]."""
    elites: tuple[Elite, ...] = ()
    """The elite pool ranked by M, best first (ties: the earlier); unscored seeds last."""
    progress: Progress = field(default_factory=Progress)
    """History for the progress plots."""
    events: tuple[str, ...] = ()
    """The latest event messages, newest first."""
    config: dict[str, Any] = field(default_factory=dict)
    """The run's search config (SearchConfig JSON)."""

    @property
    def fraction_done(self) -> float:
        """Candidates ended / N, in [0, 1]."""
        return min(1.0, self.candidates_done / self.N) if self.N else 0.0

    def elite(self, design_id: int) -> Elite | None:
        return next((e for e in self.elites if e.id == design_id), None)


def connect_readonly(run_dir: Path) -> sqlite3.Connection:
    """A read-only connection to a run's store (refused when it is not a run store)."""
    path = Path(run_dir) / STORE_FILE
    if not path.is_file():
        raise SearchError(f"{str(run_dir)!r} is not a run folder: {STORE_FILE} is missing")
    conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=5.0,
                           isolation_level=None, check_same_thread=False)
    try:
        row = conn.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
    except sqlite3.DatabaseError as exc:
        conn.close()
        raise SearchError(f"{str(path)!r} is not a readable run store: {exc}") from None
    version = None if row is None else json.loads(row[0])
    if version != SCHEMA_VERSION:
        conn.close()
        raise SearchError(f"{str(path)!r} has schema_version {version!r}; this studio reads "
                          f"{SCHEMA_VERSION}")
    return conn


def store_signature(conn: sqlite3.Connection, run_dir: Path) -> tuple[Any, ...]:
    """Changes whenever the run commits anything or its process starts or ends."""
    return (*conn.execute(_SIGNATURE_SQL).fetchone(), is_running(run_dir))


def _meta(conn: sqlite3.Connection) -> dict[str, Any]:
    return {k: json.loads(v) for k, v in conn.execute("SELECT key, value FROM meta")}


def read_snapshot(conn: sqlite3.Connection, run_dir: Path, name: str | None = None
                  ) -> RunSnapshot:
    """Everything the runs list, the gallery and the progress plots show of one run."""
    run_dir = Path(run_dir)
    conn.execute("BEGIN")  # one read transaction: a consistent view while the run writes
    try:
        meta = _meta(conn)
        rows = conn.execute(_DESIGN_SQL).fetchall()
        by_status = dict(conn.execute(
            "SELECT status, COUNT(*) FROM candidates GROUP BY status").fetchall())
        events = tuple(r[0] for r in conn.execute(
            "SELECT message FROM events ORDER BY id DESC LIMIT 5"))
    finally:
        conn.execute("COMMIT")
    status, reason = meta.get("status", "stopped"), meta.get("reason")
    if status == "running" and not is_running(run_dir):
        status, reason = "failed", ("the run process ended without closing the run "
                                    "(killed or crashed); resume continues it")
    elites, scored_auc, scored_pool, scored_steps = [], [], [], []
    steps_total = 0
    for (rid, _key, kind, dname, cid, stone, source, lineage, auc, s0, per_object, steps,
         tuned, in_pool, params, policy) in rows:
        steps_total += int(steps or 0)
        if auc is not None:
            scored_auc.append(float(auc))
            scored_pool.append(bool(in_pool))
            scored_steps.append(steps_total)
        if in_pool:
            elites.append(Elite(
                int(rid), str(dname), str(kind), None if cid is None else int(cid), int(stone),
                None if source is None else int(source), tuple(json.loads(lineage)),
                None if auc is None else float(auc), None if s0 is None else float(s0),
                json.loads(per_object) if per_object else {}, json.loads(params), str(policy),
                int(steps or 0), bool(tuned)))
    elites.sort(key=lambda e: (e.auc is None, -(e.auc or 0.0), e.id))
    config = meta.get("config") or {}
    done = sum(int(by_status.get(k, 0)) for k in ("done", "abandoned", "failed"))
    return RunSnapshot(
        name=name or run_dir.name, run_dir=run_dir, status=status, reason=reason,
        N=config.get("N"), candidates_done=done,
        candidates_running=int(by_status.get("running", 0)),
        designs_evaluated=len(scored_auc), pool_size=len(elites),
        best_auc=max(scored_auc) if scored_auc else None, env_steps=steps_total,
        updated_at=meta.get("updated_at"), elites=tuple(elites),
        progress=_progress(scored_auc, scored_pool, scored_steps), events=events,
        config=config)


def _progress(auc: list[float], in_pool: list[bool], steps: list[int]) -> Progress:
    """Running best, running median of the pool, pool size and steps per scored design."""
    n = len(auc)
    if n == 0:
        return Progress()
    median = np.empty(n)
    pooled: list[float] = []
    for k, (m, pooled_now) in enumerate(zip(auc, in_pool, strict=True)):
        if pooled_now:
            bisect.insort(pooled, m)
        p = len(pooled)
        median[k] = 0.5 * (pooled[(p - 1) // 2] + pooled[p // 2]) if p else np.nan
    return Progress(evaluated=np.arange(1, n + 1, dtype=float),
                    best=np.maximum.accumulate(np.asarray(auc, dtype=float)), median=median,
                    pool=np.cumsum(np.asarray(in_pool, dtype=float)),
                    env_steps=np.asarray(steps, dtype=float))


def read_curve(run_dir: Path, design_id: int) -> list[dict[str, float]]:
    """The S(F) curve of one design of a run ([{force, success}], empty when unscored)."""
    conn = connect_readonly(run_dir)
    try:
        row = conn.execute("SELECT curve FROM designs WHERE id = ?", (int(design_id),)
                           ).fetchone()
    finally:
        conn.close()
    if row is None:
        raise SearchError(f"run {str(run_dir)!r} has no design #{design_id}")
    return json.loads(row[0]) if row[0] else []
