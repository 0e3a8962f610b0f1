"""Interference check: fingers (thumb included) whose CAD solids overlap each other at rest or
with the fingers swung through their abduction range.

Each finger is split at its MCP centre (Y' = 0): the root (plug and the back half of the neck)
stays in its socket, the rest turns about Z' by the abduction angle. Every pair of fingers is
intersected with manifold3d in each pose of `POSES_DEG`: rest, and every finger at the lower
and at the upper end of the abduction range together (the hand's fingers swinging side by side;
two fingers turned toward each other touch like a human hand's, which is contact, not a part
overlap). A pair that shares more than `OVERLAP_TOLERANCE_MM3` in a pose is an overlap.

The volumes are exact: those of the printed finger solids. To be fast, a pair is first tested
on oriented bounding boxes, then on the fingers' `envelope`s (the outer solid before creases
and bores are cut, which contains the printed finger, so it shares at least as much); only a
pair whose envelopes overlap is intersected again, as printed and posed. Results are cached
per design.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from manifold3d import Manifold

from studio.design import FINGERS, HandDesign
from studio.errors import InfeasibleDesignError
from studio.geometry import dimensions as L
from studio.geometry.finger import envelope, finger
from studio.geometry.parts import DEFAULT_SEGMENTS
from studio.geometry.primitives import place

__all__ = [
    "OVERLAP_TOLERANCE_MM3",
    "POSES_DEG",
    "Interference",
    "Overlap",
    "check_feasible",
    "interference",
]

POSES_DEG: tuple[float, ...] = (0.0, L.JOINT_RANGES["abd"][0], L.JOINT_RANGES["abd"][1])
"""Abduction of every finger in the checked poses: rest, then both ends of the range [deg]."""
OVERLAP_TOLERANCE_MM3 = 1.0
"""Shared volume above which two fingers overlap [mm^3] (boolean round-off is far below)."""


@dataclass(frozen=True)
class Overlap:
    """Two fingers whose solids share volume in one pose."""

    first: str
    """The first finger, in FINGERS order (index, middle, ring, thumb)."""
    second: str
    """The second finger."""
    volume_mm3: float
    """Volume the two solids share [mm^3]."""
    abduction_deg: float
    """Abduction of every finger in the pose (0: at rest) [deg]."""

    def describe(self) -> str:
        pose = ("at rest" if self.abduction_deg == 0.0
                else f"with the fingers abducted {self.abduction_deg:+g} deg")
        return (f"fingers {self.first} and {self.second} overlap by {self.volume_mm3:.0f} mm3 "
                f"{pose}")

    def to_json(self) -> dict[str, Any]:
        return {"fingers": [self.first, self.second], "volume_mm3": round(self.volume_mm3, 1),
                "abduction_deg": self.abduction_deg}


@dataclass(frozen=True)
class Interference:
    """The result of the interference check of one design."""

    overlaps: tuple[Overlap, ...]
    """Every overlapping pair and pose: those at rest first, each group by volume, largest
    first (empty: feasible)."""

    @property
    def feasible(self) -> bool:
        """No two fingers overlap in any checked pose."""
        return not self.overlaps

    @property
    def worst(self) -> Overlap | None:
        """The overlap to report: the largest at rest, else the largest abducted; or None."""
        return self.overlaps[0] if self.overlaps else None

    def describe(self) -> str:
        """One line: no overlap, or the worst overlap and how many more there are."""
        if self.worst is None:
            return "no two fingers overlap at rest or across the abduction range"
        more = len(self.overlaps) - 1
        return self.worst.describe() + (f" (and {more} more overlap{'s' * (more > 1)})"
                                        if more else "")

    def to_json(self) -> dict[str, Any]:
        return {"feasible": self.feasible, "poses_deg": list(POSES_DEG),
                "overlaps": [o.to_json() for o in self.overlaps]}


def _rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    out = np.eye(4)
    out[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return out


class _Part:
    """The oriented bounding box of a posed solid (centre, axes as columns, half extents)."""

    def __init__(self, box: np.ndarray, matrix: np.ndarray) -> None:
        lo, hi = box[:3], box[3:]
        self.centre = matrix[:3, :3] @ (0.5 * (lo + hi)) + matrix[:3, 3]
        self.axes = matrix[:3, :3]
        self.half = 0.5 * (hi - lo)


def _apart(a: _Part, b: _Part) -> bool:
    """Separating-axis test of two oriented boxes: True when a plane separates them."""
    cross = np.cross(a.axes.T[:, None, :], b.axes.T[None, :, :]).reshape(9, 3)
    axes = np.vstack([a.axes.T, b.axes.T, cross])  # (15, 3) candidate separating directions
    norm = np.linalg.norm(axes, axis=1)
    axes = axes[norm > 1e-9] / norm[norm > 1e-9, None]
    ra = np.abs(axes @ a.axes) @ a.half
    rb = np.abs(axes @ b.axes) @ b.half
    return bool(np.any(np.abs(axes @ (b.centre - a.centre)) > ra + rb + 1e-6))


def _halves(local: Manifold) -> tuple[Manifold, Manifold]:
    """(root, rest) of a finger solid: Y' <= 0 stays in the socket, Y' >= 0 turns about Z'."""
    return (local.trim_by_plane((0.0, -1.0, 0.0), 0.0),
            local.trim_by_plane((0.0, 1.0, 0.0), 0.0))


@lru_cache(maxsize=512)
def _check(design: HandDesign, segments: int) -> Interference:
    outer = _halves(envelope(design, segments))
    boxes = [np.asarray(h.bounding_box(), dtype=float) for h in outer]
    printed: tuple[Manifold, Manifold] | None = None  # built only when envelopes meet
    frames = {f: L.finger_frame(design, f).matrix() for f in FINGERS}
    found: list[Overlap] = []
    for deg in POSES_DEG:
        poses = {f: (m, m @ _rot_z(deg)) for f, m in frames.items()}
        whole: dict[str, Manifold] = {}
        for f, g in itertools.combinations(FINGERS, 2):
            # Upper bound: the sum over root and rest of each (at rest the exact share; when
            # abducted, more where a turned rest swings into its own root at the neck).
            meeting = [(i, j) for i, j in itertools.product(range(2), range(2))
                       if not _apart(_Part(boxes[i], poses[f][i]), _Part(boxes[j], poses[g][j]))]
            bound = sum(float((place(outer[i], poses[f][i]) ^ place(outer[j], poses[g][j]))
                              .volume()) for i, j in meeting)
            if bound <= OVERLAP_TOLERANCE_MM3:
                continue  # the printed fingers, inside their envelopes, share even less
            printed = printed or _halves(finger(design, segments))
            if deg == 0.0:  # at rest root and rest do not overlap: the shares add up
                volume = sum(float((place(printed[i], poses[f][i])
                                    ^ place(printed[j], poses[g][j])).volume())
                             for i, j in meeting)
            else:
                for h in (f, g):
                    if h not in whole:
                        whole[h] = (place(printed[0], poses[h][0])
                                    + place(printed[1], poses[h][1]))
                volume = float((whole[f] ^ whole[g]).volume())
            if volume > OVERLAP_TOLERANCE_MM3:
                found.append(Overlap(f, g, volume, float(deg)))
    found.sort(key=lambda o: (o.abduction_deg != 0.0, -o.volume_mm3))
    return Interference(tuple(found))


def interference(design: HandDesign, *, segments: int = DEFAULT_SEGMENTS,
                 cache: bool = True) -> Interference:
    """Check a design's fingers for overlaps at rest and across the abduction range (`cache`:
    reuse the result of an equal design)."""
    return (_check if cache else _check.__wrapped__)(design, segments)


def check_feasible(design: HandDesign, hint: str = "") -> Interference:
    """The check's result, or InfeasibleDesignError (one line naming the two fingers and the
    overlap) when two fingers overlap. `hint` is appended to the message."""
    result = interference(design)
    if not result.feasible:
        raise InfeasibleDesignError(
            f"design {design.name!r} is infeasible: {result.describe()}; move their bases or "
            f"yaws apart{hint}")
    return result
