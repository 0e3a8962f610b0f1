"""Repair of an infeasible child: move its finger bases apart, else back toward a pool design.

A GA child (crossover + mutation) whose fingers overlap ([cad.md](../../docs/cad.md), the
interference check) would be thrown away. `repair` returns a feasible design near it instead:

1. **spread**: for every overlapping pair, move the two finger bases apart along the palm
   edge (`index_x` up, `middle_x` down for index-middle; the thumb down the palm and the
   finger up for a thumb pair) and turn back a yaw that points one toward the other (toward
   0, never past it), in steps that double (`spread_step`, 2x, 4x, ...), each re-checked;
   the pairs are re-read after each step. Once a step is feasible, `refine` bisections
   between it and the step before bring the design back toward the child.
2. **segment**: if the spread fails, or moves the child farther than the nearest pool design
   is (a point of the segment is nearer then), bisect the segment from the child toward the
   nearest feasible pool design; the result is the feasible end of the last bisection.

Only placement parameters (`*_x`, `*_y`, `*_yaw`) move in a spread; a segment moves every
parameter that differs from the pool design. No random draws: the same child gives the same
repair. Every call to `interference` counts as a check (cached ones too), at most
`max_checks` in all.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from studio.design import FINGERS, SEARCH_NAMES, Fingertip, HandDesign, normalize
from studio.errors import SearchError
from studio.geometry.interference import Interference, interference

__all__ = ["RepairResult", "placement_names", "repair", "spread_direction"]

RepairMethod = Literal["none", "spread", "segment"]
_INDEX = {n: i for i, n in enumerate(SEARCH_NAMES)}
_YAW_ZERO = normalize(np.zeros(len(SEARCH_NAMES)))  # (D,) normalized value of 0 mm / 0 deg


def placement_names() -> tuple[str, ...]:
    """The design-vector names a spread may move: every finger's x, y and yaw."""
    return tuple(f"{f}_{k}" for f in FINGERS for k in ("x", "y", "yaw"))


@dataclass(frozen=True)
class RepairResult:
    """What `repair` did to one child."""

    vector: np.ndarray
    """The returned design, normalized, (D,): the child itself unless `repaired`."""
    feasible: bool
    """Whether `vector` passed the interference check (False only when nothing worked)."""
    repaired: bool
    """Whether the child was infeasible and `vector` is a feasible design moved from it."""
    method: RepairMethod
    """`none` (feasible as it was, or not repaired), `spread` or `segment`."""
    distance: float
    """Normalized L2 distance from the child to `vector`."""
    checks: int
    """Interference checks made (cached ones included)."""
    before: Interference
    """The child's own check: its overlapping pairs and poses."""
    toward: int | None = None
    """Pool row the segment bisected toward (method `segment`), else None."""


def spread_direction(u: np.ndarray, check: Interference) -> np.ndarray:
    """Direction (D,) that moves every overlapping pair of `check` apart, from design `u`.

    Each component is -1, 0 or +1 (normalized units per step); a yaw component is non-zero
    only when that yaw turns its finger toward the other finger of a pair.

    Args:
      u: the design, normalized, (D,).
      check: its interference check.
    """
    d = np.zeros(len(SEARCH_NAMES))
    yaw_zero = _YAW_ZERO
    for o in check.overlaps:
        a, b = o.first, o.second  # FINGERS order: a is on the +x side of b
        if b == "thumb":
            # The thumb stands below the fingers' bases (thumb_y <= 40 < 64 <= finger y).
            d[_INDEX["thumb_y"]] -= 1.0
            d[_INDEX[f"{a}_y"]] += 1.0
            continue
        d[_INDEX[f"{a}_x"]] += 1.0
        d[_INDEX[f"{b}_x"]] -= 1.0
        ya, yb = _INDEX[f"{a}_yaw"], _INDEX[f"{b}_yaw"]
        if u[ya] > yaw_zero[ya]:  # positive yaw turns a's tip toward -x, toward b
            d[ya] -= 1.0
        if u[yb] < yaw_zero[yb]:  # negative yaw turns b's tip toward +x, toward a
            d[yb] += 1.0
    direction: np.ndarray = np.sign(d)
    return direction


def _step(u: np.ndarray, direction: np.ndarray, h: float) -> np.ndarray:
    """`u + h * direction` inside [0, 1], a yaw stopped at 0 deg rather than turned past it."""
    moved = np.clip(u + h * direction, 0.0, 1.0)
    for name in ("index_yaw", "middle_yaw", "ring_yaw"):
        j = _INDEX[name]
        if direction[j] != 0.0 and (moved[j] - _YAW_ZERO[j]) * (u[j] - _YAW_ZERO[j]) < 0.0:
            moved[j] = _YAW_ZERO[j]
    stepped: np.ndarray = moved
    return stepped


def repair(child: np.ndarray, fingertip: Fingertip, pool: np.ndarray, *,
           max_checks: int = 12, spread_step: float = 0.02, refine: int = 2,
           segment_checks: int = 5) -> RepairResult:
    """A feasible design near `child`: the child, a spread of its fingers, or a segment point.

    Args:
      child: the GA's child, normalized and clamped, (D,).
      fingertip: the child's fingertip (every check uses it).
      pool: normalized vectors of the pool designs, (P, D): where a segment may lead.
      max_checks: interference checks at most, the child's own included.
      spread_step: first spread step [normalized units per moved parameter]; each next step
        doubles.
      refine: bisections between the first feasible spread step and the one before.
      segment_checks: checks kept for the segment (its end's check, then bisections).

    Returns:
      The `RepairResult`; `feasible` is False only when neither method found a feasible design
      within `max_checks` (then `vector` is the child).
    """
    u0 = np.asarray(child, dtype=float)
    pool = np.atleast_2d(np.asarray(pool, dtype=float))
    if u0.shape != (len(SEARCH_NAMES),) or pool.shape[1:] != u0.shape or len(pool) == 0:
        raise SearchError(f"repair of a child of shape {u0.shape} toward a pool of shape "
                          f"{pool.shape}; expected ({len(SEARCH_NAMES)},) and (P, "
                          f"{len(SEARCH_NAMES)}) with P >= 1")
    if max_checks < 1 + segment_checks or segment_checks < 1:
        raise SearchError(f"repair with max_checks = {max_checks} and segment_checks = "
                          f"{segment_checks}; needs segment_checks >= 1 and max_checks >= "
                          f"1 + segment_checks")
    count = [0]

    def check(u: np.ndarray) -> Interference:
        count[0] += 1
        return interference(HandDesign.from_normalized(u, fingertip))

    def result(u: np.ndarray, method: RepairMethod, ok: bool,
               toward: int | None = None) -> RepairResult:
        return RepairResult(u, ok, ok and method != "none", method,
                            float(np.linalg.norm(u - u0)), count[0], before, toward)

    before = check(u0)
    if before.feasible:
        return result(u0, "none", True)
    found = _spread(u0, before, check, max_checks - 1 - segment_checks, spread_step, refine)
    nearest = float(np.min(np.linalg.norm(pool - u0, axis=1)))
    if found is not None and np.linalg.norm(found - u0) < nearest:
        return result(found, "spread", True)
    # No spread, or one farther than a pool design: the segment's point is nearer.
    found, row = _segment(u0, pool, check, lambda: max_checks - count[0])
    if found is not None:
        return result(found, "segment", True, row)
    return result(u0, "none", False)


def _spread(u0: np.ndarray, before: Interference, check: Callable[[np.ndarray], Interference],
            budget: int, h0: float, refine: int) -> np.ndarray | None:
    """The spread of `u0` (None if none is feasible within `budget` checks)."""
    prev, last, h = u0, before, h0
    while budget > 0:
        direction = spread_direction(prev, last)
        nxt = _step(prev, direction, h)
        if np.array_equal(nxt, prev):
            return None  # at the bounds: the pair cannot move further apart
        last = check(nxt)
        budget -= 1
        if last.feasible:
            bad, good = prev, nxt
            for _ in range(min(refine, budget)):
                mid = 0.5 * (bad + good)
                if check(mid).feasible:
                    good = mid
                else:
                    bad = mid
            return good
        prev, h = nxt, 2.0 * h
    return None


def _segment(u0: np.ndarray, pool: np.ndarray, check: Callable[[np.ndarray], Interference],
             left: Callable[[], int]) -> tuple[np.ndarray | None, int | None]:
    """The feasible point nearest `u0` on the segment toward the nearest feasible pool row,
    short of the row itself (a child moved all the way onto a pool design is no new hand)."""
    for row in np.argsort(np.linalg.norm(pool - u0, axis=1), kind="stable"):
        if left() < 1:
            break
        end = pool[int(row)]
        if not check(end).feasible:
            continue  # with the child's fingertip this pool design overlaps: try the next
        bad, good = 0.0, 1.0
        while left() > 0:
            mid = 0.5 * (bad + good)
            if check(u0 + mid * (end - u0)).feasible:
                good = mid
            else:
                bad = mid
        if good == 1.0:
            continue  # no feasible point short of the pool design itself: no new hand here
        return u0 + good * (end - u0), int(row)
    return None, None
