"""Confirmed scores: which pool designs a run re-scores before they rank in its top K, and the
paired difference of two confirmed designs.

A stone is screened at `eval_goals` goals (a small count: cheap, noisy). Before a pool design
ranks among the best `confirm_top` (K) by ranking score, the run re-scores it at
`confirm_goals` with its own seed, the same episodes for every design (its confirmed score).
The ranking score is the confirmed M where there is one, else the screened M; confirming a
design can move it down (or up), which lets the next one into the top K, until the top K is
confirmed. Each design is confirmed at most once.

Validated scores: the confirmed M of the run's best is the highest of K noisy scores, so it
overstates that design (by about its SE where the K are close). Once the run has chosen (its
chains over, its top K confirmed), it re-scores its best V and every seed at the same goal
count on held-out episodes (`SearchConfig.validation_seed`) that nothing was chosen on; the
validated M, and the paired difference of two validated designs, carry no selection bias.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from studio.errors import SearchError
from studio.search.store import RunStore

__all__ = ["paired_difference", "source_m", "unconfirmed_top", "unvalidated", "validation_set"]


def unconfirmed_top(store: RunStore, k: int) -> pd.DataFrame:
    """The designs of the pool's best `k` by ranking score without a confirmed score, best
    first (empty when the top `k` is confirmed, or `k` is 0)."""
    if k <= 0:
        return store.top(0)
    top = store.top(k, pool_only=True)
    return top[~top.confirmed]


def validation_set(store: RunStore, v: int) -> pd.DataFrame:
    """The designs a chosen run validates: the pool's best `v` by ranking score and every
    seed, best first then the seeds by id (empty when `v` is 0)."""
    if v <= 0:
        return store.top(0)
    top = store.top(v, pool_only=True)
    designs = store.designs()
    seeds = designs[(designs.kind == "seed") & ~designs.id.isin(top.id)]
    return pd.concat([top, seeds], ignore_index=True) if len(seeds) else top


def unvalidated(store: RunStore, v: int) -> pd.DataFrame:
    """The designs of `validation_set` without a validated score."""
    todo = validation_set(store, v)
    return todo[~todo.validated] if "validated" in todo.columns else todo


def source_m(row: pd.Series, at: float | None = None) -> float | None:
    """The M a chain's threshold is taken from (`q_frac`): design `row`'s confirmed M when it
    has one (confirmed by time `at`, when given: a candidate's sampling time), else its
    screened M; None when it has neither.

    The confirmed score, where there is one, because the screened one of a design that made
    the top K is biased upward (it was chosen for being high: a screened 92.85 confirmed at
    88.61), and a q taken from it refuses the design's neighbours for the source's luck. The
    price: a stone's 4-goal screen is then compared with a 32-goal mean, not paired on its
    own episodes (docs/search.md#the-chains-threshold). A run records each chain's q when it
    samples the candidate (one chain, one q); `at` recomputes it for a candidate of a store
    that did not record it.
    """
    confirmed_at = row.get("confirmed_at")
    if confirmed_at is not None and not pd.isna(confirmed_at) \
            and (at is None or float(confirmed_at) <= at) \
            and not pd.isna(row.get("confirmed_auc")):
        return float(row["confirmed_auc"])
    auc = row.get("auc")
    return None if auc is None or pd.isna(auc) else float(auc)


def paired_difference(store: RunStore, a: int, b: int, *, held_out: bool = False
                      ) -> dict[str, Any]:
    """Confirmed M(B) - M(A) of designs `a` and `b` with its paired standard error; with
    `held_out`, the validated M (held-out episodes) of both.

    `studio.task.metric.paired_difference`'s semantics and document (`a`, `b` and `seed` in
    place of `episodes`):
    both designs were re-scored with the same goals and seed, so they saw the same episodes,
    d_g = M_g(B) - M_g(A) over goal indices g are paired and diff_se = sd(d_g) / sqrt(G).
    """
    from studio.task.auc import CI95_Z, mean_se

    stage = "validated" if held_out else "confirmed"
    rows = {rid: store.design(rid) for rid in (a, b)}
    for rid, row in rows.items():
        if not row[stage]:
            raise SearchError(f"design #{rid} has no {stage} score; a paired comparison "
                              f"needs two {stage} designs")
    ra, rb = rows[a], rows[b]
    same = (int(ra[f"{stage}_goals"]), int(ra[f"{stage}_seed"])) == (
        int(rb[f"{stage}_goals"]), int(rb[f"{stage}_seed"]))
    if not same:
        raise SearchError(f"designs #{a} and #{b} were {stage} on other episodes (goals "
                          f"{ra[f'{stage}_goals']} vs {rb[f'{stage}_goals']}, seed "
                          f"{ra[f'{stage}_seed']} vs {rb[f'{stage}_seed']}); they cannot "
                          f"be compared paired")
    d = (np.asarray(rb[f"{stage}_per_goal"], dtype=float)
         - np.asarray(ra[f"{stage}_per_goal"], dtype=float))  # (G,)
    diff, se = mean_se(d)
    finite = math.isfinite(se)
    return {"a": int(a), "b": int(b), "auc_a": round(float(ra[f"{stage}_auc"]), 4),
            "auc_b": round(float(rb[f"{stage}_auc"]), 4), "diff": round(diff, 4),
            "diff_se": round(se, 4) if finite else None,
            "diff_ci95": ([round(diff - CI95_Z * se, 4), round(diff + CI95_Z * se, 4)]
                          if finite else None),
            "goals": int(ra[f"{stage}_goals"]), "seed": int(ra[f"{stage}_seed"])}
