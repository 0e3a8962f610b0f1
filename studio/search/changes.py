"""What a searched design changed from its seed: the largest parameter changes, in their units,
and the fingertip if it is another; the gallery's cards and the README's line on the demo's
best design read it."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from studio.design import PARAMETERS

__all__ = ["Change", "SeedChanges", "seed_changes"]

_TOLERANCE = 1e-6
"""A parameter that moved less than this [its unit] has not changed."""


@dataclass(frozen=True)
class Change:
    """One parameter's change from the seed."""

    name: str
    """The parameter (`ring_x`)."""
    delta: float
    """The design's value minus the seed's [unit]."""
    unit: str
    """mm or deg."""

    def describe(self) -> str:
        """`ring x +2.0 mm`."""
        return f"{self.name.replace('_', ' ')} {self.delta:+.1f} {self.unit}"


@dataclass(frozen=True)
class SeedChanges:
    """A design against its seed."""

    seed: str
    """The seed's name (`v5`)."""
    changes: tuple[Change, ...]
    """Every numeric parameter that changed, the largest |delta| first (mm and deg alike:
    a designer reads both as a step of the same size)."""
    fingertip: tuple[str, str] | None
    """(seed's, design's) fingertip when they differ, else None."""
    parameters: int
    """Parameters in all, the fingertip included."""

    @property
    def differ(self) -> int:
        """Parameters that differ, the fingertip included."""
        return len(self.changes) + (self.fingertip is not None)

    def describe(self, top: int = 3) -> str:
        """`from v5: ring x +2.0 mm, middle yaw -1.7 deg, ring yaw -1.6 deg; 19 of 20
        parameters differ` (`the seed v5 itself` with no change)."""
        if not self.changes and self.fingertip is None:
            return f"the seed {self.seed} itself"
        parts = [c.describe() for c in self.changes[:top]]
        if self.fingertip is not None:
            parts.append(f"fingertip {self.fingertip[0]} → {self.fingertip[1]}")
        return (f"from {self.seed}: {', '.join(parts)}; {self.differ} of {self.parameters} "
                f"parameters differ")


def seed_changes(parameters: Mapping[str, object], seed: Mapping[str, object],
                 seed_name: str) -> SeedChanges:
    """The changes of a design's `parameters` from its `seed`'s (both as
    `HandDesign.parameters()` gives them)."""
    changes = []
    tip = None
    for spec in PARAMETERS:
        a, b = seed.get(spec.name), parameters.get(spec.name)
        if spec.min is None or spec.max is None:  # the fingertip: a choice
            if a != b:
                tip = (str(a), str(b))
            continue
        delta = float(b) - float(a)  # type: ignore[arg-type]
        if abs(delta) > _TOLERANCE:
            changes.append(Change(spec.name, delta, spec.unit))
    changes.sort(key=lambda c: -abs(c.delta))
    return SeedChanges(seed_name, tuple(changes), tip, len(PARAMETERS))
