"""The CLI's feasibility rule in the studio: which fingers overlap, said beside their placement
sliders, with the way to move them apart (the check itself is
`studio.geometry.interference`)."""

from __future__ import annotations

from studio.design import FINGERS, HandDesign
from studio.geometry.interference import Interference, Overlap

__all__ = ["overlap_advice", "placement_notes"]


def overlap_advice(design: HandDesign, overlap: Overlap, finger: str) -> str:
    """One line for the placement folder of `finger` (one of the pair of `overlap`): the other
    finger, the shared volume, and which way `finger`'s base moves the pair apart."""
    other = overlap.second if finger == overlap.first else overlap.first
    dx = float(getattr(design, f"{other}_x")) - float(getattr(design, f"{finger}_x"))
    dy = float(getattr(design, f"{other}_y")) - float(getattr(design, f"{finger}_y"))
    axis, gap = ("x", dx) if abs(dx) >= abs(dy) else ("y", dy)
    away = "lower" if gap >= 0 else "raise"
    toward = "raise" if gap >= 0 else "lower"
    where = ("at rest" if overlap.abduction_deg == 0.0
             else f"abducted {overlap.abduction_deg:+g} deg")
    return (f"Overlaps {other} by {overlap.volume_mm3:.0f} mm3 {where} ({other} is "
            f"{abs(gap):.1f} mm away in {axis}): {away} {finger} {axis} or {toward} {other} "
            f"{axis}, or turn their yaws apart.")


def placement_notes(design: HandDesign, check: Interference) -> dict[str, str]:
    """The note of every finger's placement folder ("" for a finger that overlaps none): the
    worst overlap of each of its pairs, as `overlap_advice` words it."""
    notes: dict[str, list[str]] = {f: [] for f in FINGERS}
    seen: set[tuple[str, str]] = set()
    for overlap in check.overlaps:  # worst first: at rest, then by volume
        pair = (overlap.first, overlap.second)
        if pair in seen:
            continue
        seen.add(pair)
        for finger in pair:
            notes[finger].append(overlap_advice(design, overlap, finger))
    return {f: " ".join(lines) for f, lines in notes.items()}
