"""Repair of an overlapping GA child: the spread of its finger bases, the segment fallback."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from studio.design import PRESETS, SEARCH_NAMES, HandDesign
from studio.errors import SearchError
from studio.geometry.interference import Interference, Overlap, interference
from studio.search import repair
from studio.search.repair import placement_names, spread_direction

D = len(SEARCH_NAMES)
J = {n: i for i, n in enumerate(SEARCH_NAMES)}
V5 = PRESETS["v5"]
POOL = np.array([PRESETS["v3"].normalized(), V5.normalized()])  # (2, D)


def _child(**params: float) -> np.ndarray:
    """v5 with `params` changed, normalized, after checking that its fingers overlap."""
    design = dataclasses.replace(V5, **params)
    assert not interference(design).feasible
    return design.normalized()


def _feasible(u: np.ndarray, tip: str = "flat") -> bool:
    return interference(HandDesign.from_normalized(u, tip)).feasible  # type: ignore[arg-type]


def test_a_feasible_child_is_returned_unchanged_after_one_check():
    u = V5.normalized()
    r = repair(u, "flat", POOL)
    assert (r.method, r.repaired, r.feasible, r.checks, r.distance) == ("none", False, True, 1,
                                                                        0.0)
    assert np.array_equal(r.vector, u) and r.before.feasible and r.toward is None


def test_bases_pushed_together_are_spread_apart_by_their_placement_only():
    u = _child(index_x=14.0, middle_x=4.0)  # 10 mm apart for 19 mm wide fingers
    r = repair(u, "flat", POOL)
    assert (r.method, r.repaired, r.feasible) == ("spread", True, True)
    assert _feasible(r.vector)
    assert ("index", "middle") in {(o.first, o.second) for o in r.before.overlaps}
    moved = {n for n in SEARCH_NAMES if r.vector[J[n]] != u[J[n]]}
    assert moved == {"index_x", "middle_x"}  # v5's yaws are 0: nothing to turn back
    assert r.vector[J["index_x"]] > u[J["index_x"]] and r.vector[J["middle_x"]] < u[J["middle_x"]]
    assert r.distance == pytest.approx(np.linalg.norm(r.vector - u))
    # v5's own bases are 28 mm apart, 0.35 + 0.25 normalized from the child: the repair stays
    # well inside that
    assert r.distance < 0.25
    assert 2 <= r.checks <= 12


def test_yaws_turned_toward_each_other_are_turned_back_not_past_zero():
    u = _child(index_yaw=12.0, middle_yaw=-12.0)
    r = repair(u, "flat", POOL)
    assert (r.method, r.feasible) == ("spread", True) and _feasible(r.vector)
    design = HandDesign.from_normalized(r.vector, "flat")
    assert 0.0 <= design.index_yaw < 12.0 and -12.0 < design.middle_yaw <= 0.0
    assert {n for n in SEARCH_NAMES if r.vector[J[n]] != u[J[n]]} <= set(placement_names())
    assert r.distance < 0.3 and r.checks <= 12


def test_the_repair_is_deterministic():
    u = _child(index_x=14.0, middle_x=4.0, ring_yaw=-10.0)
    a, b = repair(u, "flat", POOL), repair(u, "flat", POOL)
    assert np.array_equal(a.vector, b.vector) and (a.method, a.checks) == (b.method, b.checks)


def test_a_child_the_spread_takes_farther_than_the_pool_goes_down_the_segment():
    # Swapped bases (index 12 mm on the ring side of the middle finger), the index turned
    # 20 deg into the middle: a spread must move three parameters most of their way back and
    # moves farther than v5 is; a point on the segment toward v5 is nearer.
    u = _child(index_x=8.0, middle_x=20.0, index_yaw=20.0)
    r = repair(u, "flat", POOL)
    assert (r.method, r.repaired, r.feasible, r.toward) == ("segment", True, True, 1)
    assert _feasible(r.vector)
    to_v5 = POOL[1] - u
    t = float(np.dot(r.vector - u, to_v5) / np.dot(to_v5, to_v5))
    assert 0.0 < t <= 1.0 and np.allclose(r.vector, u + t * to_v5)  # on the segment
    assert r.distance < np.linalg.norm(to_v5)
    assert r.checks <= 12


def test_a_spread_out_of_checks_falls_back_to_the_segment_within_the_limit():
    u = _child(index_x=14.0, middle_x=4.0)
    r = repair(u, "flat", POOL, spread_step=1e-4)  # 6 steps reach 0.0063: not enough
    assert (r.method, r.feasible, r.toward) == ("segment", True, 1) and _feasible(r.vector)
    assert r.checks == 12  # 1 (child) + 6 (spread) + 1 (v5) + 4 bisections
    r = repair(u, "flat", POOL, max_checks=8, segment_checks=7, spread_step=1e-4)
    assert (r.method, r.checks) == ("segment", 8)  # no spread at all: its budget is 0


def test_spread_direction_worked_example():
    u = V5.normalized()
    u[J["index_yaw"]] = 0.2  # 9 deg: its tip toward -x, the middle finger
    u[J["middle_yaw"]] = 0.4  # -7 deg: its tip toward +x, the index finger
    u[J["ring_yaw"]] = 0.9  # -4.5 deg: toward the middle finger too
    im, mr = Overlap("index", "middle", 10.0, 0.0), Overlap("middle", "ring", 5.0, 0.0)
    d = spread_direction(u, Interference((im,)))
    want = {"index_x": 1, "middle_x": -1, "index_yaw": -1, "middle_yaw": 1}
    assert {n: d[J[n]] for n in SEARCH_NAMES if d[J[n]]} == want
    # middle between two overlaps: pushed both ways, it stays; its yaw toward the index
    # finger is still turned back
    d = spread_direction(u, Interference((im, mr)))
    want = {"index_x": 1, "ring_x": -1, "index_yaw": -1, "middle_yaw": 1, "ring_yaw": 1}
    assert {n: d[J[n]] for n in SEARCH_NAMES if d[J[n]]} == want
    # a thumb pair: the thumb down the palm, the finger up
    d = spread_direction(u, Interference((Overlap("index", "thumb", 7.0, 0.0),)))
    assert {n: d[J[n]] for n in SEARCH_NAMES if d[J[n]]} == {"thumb_y": -1, "index_y": 1}


def test_a_thumb_overlap_is_spread():
    u = _child(thumb_y=40.0, index_y=64.0, thumb_yaw=-45.0)
    r = repair(u, "flat", POOL)
    assert (r.method, r.feasible) == ("spread", True) and _feasible(r.vector)
    assert r.vector[J["thumb_y"]] < u[J["thumb_y"]] and r.vector[J["index_y"]] > u[J["index_y"]]


def test_bad_arguments_are_refused_with_the_shapes_and_limits():
    with pytest.raises(SearchError, match=r"child of shape \(3,\) toward a pool of shape "
                                          r"\(2, 19\); expected \(19,\) and \(P, 19\)"):
        repair(np.zeros(3), "flat", POOL)
    with pytest.raises(SearchError, match=r"pool of shape \(0, 19\).*with P >= 1"):
        repair(V5.normalized(), "flat", np.zeros((0, D)))
    with pytest.raises(SearchError, match="max_checks = 4 and segment_checks = 5; needs"):
        repair(V5.normalized(), "flat", POOL, max_checks=4)


def test_a_segment_whose_only_feasible_point_is_the_pool_design_is_no_repair():
    from studio.search.repair import _segment

    u0 = np.full(D, 0.3)
    pool = np.array([np.full(D, 0.6), np.full(D, 0.9)])
    ends = {tuple(p) for p in pool}

    def check(x: np.ndarray) -> Interference:  # only the pool designs themselves are feasible
        ok = tuple(x) in ends
        return Interference(()) if ok else Interference((Overlap("index", "middle", 1.0, 0.0),))

    budget = [40]

    def left() -> int:
        budget[0] -= 1
        return max(budget[0], 0)

    found, row = _segment(u0, pool, check, left)
    assert found is None and row is None  # not the pool design itself, with another tip
