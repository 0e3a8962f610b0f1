"""Racing: a design is scored in goal batches and dropped as soon as a paired test says it is
worse than a reference design of the pool (docs/search.md#racing).

Every design of a run plays the same episodes at the run's seed (goal index g is the same
start, goal and force direction for every hand), so a candidate's per-goal M after each batch
pairs with the reference's confirmed per-goal M on the same goal indices:
d_g = M_g(candidate) - M_g(reference), and the candidate is dropped when

    mean(d) + z * SE(d) < 0          (SE(d) = sd(d) / sqrt(G), at least 2 goals)

that is, when even the optimistic end of its paired interval is below the reference. A
survivor is scored on to the race's full goal count, which is the run's confirmation count:
its score there is its confirmed score, so a raced design is never confirmed twice. The
reference is the pool's K-th design by ranking score (`reference`), the design a newcomer
must beat to enter the top K; while the pool has fewer than K confirmed designs, the lowest of
them. Racing is F-Race's and Hyperband's idea in the form of a sequential paired t bound (as
Optuna's WilcoxonPruner, which tests (instance, goal) cells); the bound is checked after every
batch, so a design equal to its reference is dropped more often than a single test at z
would (measured: docs/search.md#racing).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from studio.errors import SearchError

if TYPE_CHECKING:
    from studio.search.store import RunStore
    from studio.task.metric import Evaluation

__all__ = ["RaceResult", "race", "reference"]


@dataclass(frozen=True)
class RaceResult:
    """How a design's race ended."""

    dropped: bool
    """The paired bound fell below zero after one of its batches (the last included: a design
    still below its reference at the full goal count is dropped, not pooled)."""
    goals: int
    """Goals per instance and force level the design was scored on."""
    diff: float
    """mean(d): its M minus the reference's on those goals [points]."""
    diff_se: float | None
    """SE(d) [points] (None at one goal)."""
    against: int | None = None
    """designs.id of the reference (None: given as numbers only)."""

    def to_json(self) -> dict[str, Any]:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def race(first: Evaluation, score_batch: Callable[[int, int], Evaluation],
         against: Sequence[float], *, batch: int, goals: int, z: float = 2.0,
         against_id: int | None = None) -> tuple[Evaluation, RaceResult]:
    """Race a design scored on its first batch (`first`, goals 0..) against the reference's
    per-goal M `against`, batch by batch, to `goals` goals or its drop.

    Args:
      first: the design's evaluation of goals `0 .. first.goals - 1`.
      score_batch: `score_batch(offset, n)` scores goals `offset .. offset + n - 1`
        (`studio.task.metric.evaluate(goal_offset=offset, goals=n)`).
      against: the reference's M of each goal index [%], at least `goals` of them, at the
        same seed and benchmark.
      batch: goals per further batch (>= 1).
      goals: the race's full goal count (the run's confirmation count).
      z: the drop bound in paired SE.
      against_id: the reference's designs.id, for the record.

    Returns:
      The design's evaluation of every goal it ran (`studio.task.metric.combine` of its
      batches) and how the race ended.
    """
    from studio.task.metric import combine

    ref = np.asarray(against, dtype=float)
    if ref.size < goals:
        raise SearchError(f"a race to {goals} goals needs the reference's M at {goals} goals; "
                          f"it has {ref.size}")
    if batch < 1 or first.goal_offset != 0:
        raise SearchError("a race starts from a design's first goals, in batches of >= 1")
    ev = first
    while True:
        d = np.asarray(ev.per_goal, dtype=float) - ref[:ev.goals]  # (G,)
        diff = float(d.mean())
        se = float(d.std(ddof=1) / math.sqrt(d.size)) if d.size > 1 else math.nan
        dropped = math.isfinite(se) and diff + z * se < 0.0
        if dropped or ev.goals >= goals:
            return ev, RaceResult(dropped, int(ev.goals), diff,
                                  se if math.isfinite(se) else None, against_id)
        ev = combine(ev, score_batch(ev.goals, min(batch, goals - ev.goals)))


def reference(store: RunStore, k: int, goals: int, seed: int
              ) -> tuple[int, tuple[float, ...]] | None:
    """The design a candidate races against: of the pool's best `k` by ranking score, the
    lowest one confirmed at `goals` or more with `seed` (the K-th when the top K is
    confirmed), with its per-goal M; None when no pool design is confirmed so."""
    if k <= 0:
        return None
    top = store.top(k, pool_only=True)
    for _, row in top.iloc[::-1].iterrows():
        if not bool(row["confirmed"]):
            continue
        per_goal = row["confirmed_per_goal"]
        if per_goal is None or int(row["confirmed_goals"]) < goals \
                or int(row["confirmed_seed"]) != seed:
            continue
        return int(row["id"]), tuple(float(v) for v in per_goal)[:goals]
    return None
