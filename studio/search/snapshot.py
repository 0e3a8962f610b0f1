"""RunSnapshot: what the studio shows of a search run, built from rows of its store.

Read one with `RunStore.open(DIR, readonly=True).snapshot()`; `RunStore.signature()` is the
cheap poll that tells when a new snapshot is due. This module holds no SQL.
"""

from __future__ import annotations

import bisect
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from studio.design import HandDesign
from studio.search.lock import is_running

ENDED: tuple[str, ...] = ("done", "abandoned", "failed", "infeasible")
"""Statuses of a candidate whose chain is over (infeasible: its fingers overlap, never run)."""

__all__ = ["SNAPSHOT_COLUMNS", "Elite", "Progress", "RunSnapshot", "build_snapshot"]

SNAPSHOT_COLUMNS = ("id", "key", "kind", "name", "candidate_id", "stone", "source_id", "lineage",
                    "auc", "success_at_zero", "per_object", "env_steps", "fine_tuned", "in_pool",
                    "parameters", "policy", "policy_sha256", "vector", "auc_se",
                    "confirmed_auc", "confirmed_auc_se", "confirmed_success_at_zero",
                    "confirmed_per_object", "confirmed_goals", "validated_auc",
                    "validated_auc_se", "validated_goals", "validated_seed", "validated_per_goal")
"""Columns of `designs` a snapshot reads, in the order `build_snapshot` takes its rows."""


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
    """Screened M [%] (at the run's `eval_goals`); None for a seed not scored yet."""
    success_at_zero: float | None
    """Screened S(0), success rate without external force."""
    per_object: dict[str, float]
    """Screened M per object [%]."""
    parameters: dict[str, Any]
    """Every design parameter by name (`HandDesign.parameters()`)."""
    policy: str
    """Its expert policy file, relative to the run folder."""
    env_steps: int
    """Environment steps spent fine-tuning it."""
    fine_tuned: bool
    """Whether its policy was fine-tuned (False: it passed q with its source's policy)."""
    policy_sha256: str = ""
    """sha256 the run recorded for its policy file."""
    vector: tuple[float, ...] = ()
    """Its normalized design vector."""
    auc_se: float | None = None
    """Standard error of the screened M [%] (None: one goal, or a store before SEs)."""
    confirmed_auc: float | None = None
    """Confirmed M [%] (re-scored at `confirmed_goals`); None: not confirmed."""
    confirmed_auc_se: float | None = None
    """Standard error of the confirmed M [%]."""
    confirmed_success_at_zero: float | None = None
    """Confirmed S(0)."""
    confirmed_per_object: dict[str, float] = field(default_factory=dict)
    """Confirmed M per object [%]."""
    confirmed_goals: int | None = None
    """Goals per instance and force level of the confirmation."""
    validated_auc: float | None = None
    """Validated M [%]: re-scored on held-out episodes once the run had chosen its best
    (docs/search.md#validated-scores); None: not validated."""
    validated_auc_se: float | None = None
    """Standard error of the validated M [%]."""
    validated_goals: int | None = None
    """Goals per instance and force level of the validation."""
    validated_seed: int | None = None
    """The held-out episode seed of the validation."""
    validated_per_goal: tuple[float, ...] = ()
    """Validated M of each goal index [%] (paired differences between validated designs)."""

    @property
    def confirmed(self) -> bool:
        """Whether the design has a confirmed score."""
        return self.confirmed_auc is not None

    @property
    def validated(self) -> bool:
        """Whether the design has a validated score."""
        return self.validated_auc is not None

    @property
    def score(self) -> float | None:
        """The ranking score: the confirmed M where there is one, else the screened M [%]."""
        return self.confirmed_auc if self.confirmed else self.auc

    @property
    def score_se(self) -> float | None:
        """Standard error of `score` [%] (None where unknown)."""
        return self.confirmed_auc_se if self.confirmed else self.auc_se

    def validated_vs(self, other: Elite) -> tuple[float, float] | None:
        """Validated M(self) - M(other) and its paired SE [%] (the same held-out episodes);
        None unless both are validated on the same goals and seed."""
        from studio.task.auc import mean_se

        if not (self.validated and other.validated) or (
                self.validated_goals, self.validated_seed) != (other.validated_goals,
                                                               other.validated_seed) \
                or len(self.validated_per_goal) != len(other.validated_per_goal):
            return None
        return mean_se(np.subtract(self.validated_per_goal, other.validated_per_goal))

    def design(self, run: str = "") -> HandDesign:
        """The design, named after the run and the row (`RUN-d<id>-<name>`)."""
        label = f"{run}-d{self.id}-{self.name}" if run else f"d{self.id}-{self.name}"
        return HandDesign.from_parameters(self.parameters, name=label[:64])

    @property
    def label(self) -> str:
        """Short text naming it in menus: `design 26 c17s1 (M 88.3 % confirmed)`, M the
        ranking score marked confirmed or screened (a rank reads `rank 1`, never `#`)."""
        m = ("unscored" if self.score is None
             else f"M {self.score:.1f} % {'confirmed' if self.confirmed else 'screened'}")
        return f"design {self.id} {self.name} ({m})"


@dataclass(frozen=True)
class Progress:
    """The run's history, one entry per scored design in commit (id) order."""

    evaluated: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Designs evaluated so far, 1..n (n,)."""
    best: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Best ranking score (confirmed M where there is one) of the designs scored so far [%]
    (n,)."""
    median: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Median ranking score of the scored elite pool so far [%] (n,)."""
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
    """Candidates whose chain ended (done, abandoned, failed or infeasible)."""
    candidates_running: int = 0
    """Candidates whose chain is under way."""
    designs_evaluated: int = 0
    """Designs with a score, seeds included."""
    pool_size: int = 0
    """Designs in the elite pool."""
    best_auc: float | None = None
    """Best ranking score so far (confirmed M where there is one, else screened) [%]."""
    env_steps: int = 0
    """Environment steps spent fine-tuning, all designs."""
    updated_at: float | None = None
    """Last write of the run's meta [s since the epoch]."""
    active_s: float | None = None
    """The run's working time so far [s] (its run processes' wall time, pauses left out;
    None: recorded before it was)."""
    elites: tuple[Elite, ...] = ()
    """The elite pool ranked by ranking score (`Elite.score`), best first (ties: the
    earlier); unscored seeds last."""
    progress: Progress = field(default_factory=Progress)
    """History for the progress plots."""
    events: tuple[str, ...] = ()
    """The latest event messages, newest first."""
    config: dict[str, Any] = field(default_factory=dict)
    """The run's search config (SearchConfig JSON)."""
    metric_version: str | None = None
    """The metric the run scores under (None: recorded before versions were, grasp-v1)."""
    verified: frozenset[int] = frozenset()
    """Elites whose policy file exists and matches its recorded sha256 (the runs watcher
    checks them off the UI thread; only these are offered to play or evaluate)."""

    @property
    def fraction_done(self) -> float:
        """Candidates ended / N, in [0, 1]; with a wall budget (config `wall_s`) the larger
        of that and working time / wall_s (a finished run: 1)."""
        if self.status == "finished":
            return 1.0
        done = min(1.0, self.candidates_done / self.N) if self.N else 0.0
        wall = self.wall_s
        if wall and self.active_s is not None:
            done = max(done, min(1.0, self.active_s / wall))
        return done

    @property
    def wall_s(self) -> float | None:
        """The run's wall budget [s] (config `wall_s`; None: N alone decides)."""
        v = self.config.get("wall_s")
        return None if v is None else float(v)

    def elite(self, design_id: int) -> Elite | None:
        return next((e for e in self.elites if e.id == design_id), None)

    @property
    def reference(self) -> Elite | None:
        """The seed with the best validated M: what a validated design is compared with
        (None: no seed is validated)."""
        seeds = [e for e in self.elites if e.kind == "seed" and e.validated]
        return max(seeds, key=lambda e: (e.validated_auc, -e.id)) if seeds else None


def build_snapshot(run_dir: Path, name: str | None, meta: dict[str, Any],
                   rows: list[tuple[Any, ...]], by_status: dict[str, int],
                   events: tuple[str, ...]) -> RunSnapshot:
    """Everything the runs list, the gallery and the progress plots show of one run.

    Args:
      meta: the store's meta table, decoded.
      rows: `designs` rows in id order, SNAPSHOT_COLUMNS (JSON columns still encoded).
      by_status: candidates per status.
      events: the latest event messages, newest first.
    """
    run_dir = Path(run_dir)
    status, reason = meta.get("status", "stopped"), meta.get("reason")
    if status == "running" and not is_running(run_dir):
        status, reason = "failed", ("the run process ended without closing the run "
                                    "(killed or crashed); resume continues it")
    elites, scored_auc, scored_pool, scored_steps = [], [], [], []
    steps_total = 0
    for (rid, _key, kind, dname, cid, stone, source, lineage, auc, s0, per_object, steps,
         tuned, in_pool, params, policy, sha, vector, auc_se, c_auc, c_se, c_s0, c_per_object,
         c_goals, v_auc, v_se, v_goals, v_seed, v_per_goal) in rows:
        steps_total += int(steps or 0)
        if auc is not None:
            scored_auc.append(float(auc if c_auc is None else c_auc))  # the ranking score
            scored_pool.append(bool(in_pool))
            scored_steps.append(steps_total)
        if in_pool:
            elites.append(Elite(
                int(rid), str(dname), str(kind), None if cid is None else int(cid), int(stone),
                None if source is None else int(source), tuple(json.loads(lineage)),
                _float(auc), _float(s0), json.loads(per_object) if per_object else {},
                json.loads(params), str(policy), int(steps or 0), bool(tuned), str(sha or ""),
                tuple(json.loads(vector)) if vector else (), _float(auc_se), _float(c_auc),
                _float(c_se), _float(c_s0), json.loads(c_per_object) if c_per_object else {},
                None if c_goals is None else int(c_goals), _float(v_auc), _float(v_se),
                None if v_goals is None else int(v_goals),
                None if v_seed is None else int(v_seed),
                tuple(json.loads(v_per_goal)) if v_per_goal else ()))
    elites.sort(key=lambda e: (e.score is None, -(e.score or 0.0), e.id))
    config = meta.get("config") or {}
    done = sum(int(by_status.get(k, 0)) for k in ENDED)
    return RunSnapshot(
        name=name or run_dir.name, run_dir=run_dir, status=status, reason=reason,
        N=config.get("N"), candidates_done=done,
        candidates_running=int(by_status.get("running", 0)),
        designs_evaluated=len(scored_auc), pool_size=len(elites),
        best_auc=max(scored_auc) if scored_auc else None, env_steps=steps_total,
        updated_at=meta.get("updated_at"), active_s=_float(meta.get("active_s")),
        elites=tuple(elites),
        progress=_progress(scored_auc, scored_pool, scored_steps), events=events,
        config=config, metric_version=meta.get("metric_version"))


def _float(v: Any) -> float | None:
    return None if v is None else float(v)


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
